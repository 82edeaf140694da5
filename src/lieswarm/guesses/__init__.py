"""Initial guesses for the direct solver: geodesics, detours, roundabouts, repairs, moves and relaxation."""

from lieswarm.guesses.core import CLEARANCE as CLEARANCE
from lieswarm.guesses.core import PLANNING_INTERVALS as PLANNING_INTERVALS
from lieswarm.guesses.core import RELAXATION_FLOOR as RELAXATION_FLOOR
from lieswarm.guesses.core import RELAXATION_ITERATIONS as RELAXATION_ITERATIONS
from lieswarm.guesses.core import RELAXATION_MEMORY as RELAXATION_MEMORY
from lieswarm.guesses.core import RELAXATION_STILL as RELAXATION_STILL
from lieswarm.guesses.core import RELAXATION_TOLERANCE as RELAXATION_TOLERANCE
from lieswarm.guesses.core import Guess as Guess
from lieswarm.guesses.core import PointMassRelaxation as PointMassRelaxation
from lieswarm.guesses.core import agent_energies as agent_energies
from lieswarm.guesses.core import conflicting_pairs as conflicting_pairs
from lieswarm.guesses.core import controls_from_configurations as controls_from_configurations
from lieswarm.guesses.core import detour_guess as detour_guess
from lieswarm.guesses.core import drive_path as drive_path
from lieswarm.guesses.core import flipped_guess as flipped_guess
from lieswarm.guesses.core import geodesic_guess as geodesic_guess
from lieswarm.guesses.core import geodesic_path as geodesic_path
from lieswarm.guesses.core import guess_margins as guess_margins
from lieswarm.guesses.core import inside_domain as inside_domain
from lieswarm.guesses.core import lift_positions as lift_positions
from lieswarm.guesses.core import pair_safety_distances as pair_safety_distances
from lieswarm.guesses.core import positions_of as positions_of
from lieswarm.guesses.core import relaxed_guess as relaxed_guess
from lieswarm.guesses.core import rerouted_guess as rerouted_guess
from lieswarm.guesses.core import roundabout_guess as roundabout_guess
from lieswarm.guesses.core import separate_paths as separate_paths
