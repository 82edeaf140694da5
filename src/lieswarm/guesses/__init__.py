"""Initial guesses for the direct solver: geodesics, detours, roundabouts, repairs, moves and relaxation."""

from lieswarm.guesses.detours import PLANNING_INTERVALS as PLANNING_INTERVALS
from lieswarm.guesses.detours import detour_guess as detour_guess
from lieswarm.guesses.guess import CLEARANCE as CLEARANCE
from lieswarm.guesses.guess import Guess as Guess
from lieswarm.guesses.guess import agent_energies as agent_energies
from lieswarm.guesses.guess import controls_from_configurations as controls_from_configurations
from lieswarm.guesses.guess import guess_margins as guess_margins
from lieswarm.guesses.guess import inside_domain as inside_domain
from lieswarm.guesses.guess import pair_safety_distances as pair_safety_distances
from lieswarm.guesses.guess import positions_of as positions_of
from lieswarm.guesses.moves import flipped_guess as flipped_guess
from lieswarm.guesses.moves import rerouted_guess as rerouted_guess
from lieswarm.guesses.paths import conflicting_pairs as conflicting_pairs
from lieswarm.guesses.paths import drive_path as drive_path
from lieswarm.guesses.paths import geodesic_guess as geodesic_guess
from lieswarm.guesses.paths import geodesic_path as geodesic_path
from lieswarm.guesses.paths import lift_positions as lift_positions
from lieswarm.guesses.relaxation import RELAXATION_FLOOR as RELAXATION_FLOOR
from lieswarm.guesses.relaxation import RELAXATION_ITERATIONS as RELAXATION_ITERATIONS
from lieswarm.guesses.relaxation import RELAXATION_MEMORY as RELAXATION_MEMORY
from lieswarm.guesses.relaxation import RELAXATION_STILL as RELAXATION_STILL
from lieswarm.guesses.relaxation import RELAXATION_TOLERANCE as RELAXATION_TOLERANCE
from lieswarm.guesses.relaxation import PointMassRelaxation as PointMassRelaxation
from lieswarm.guesses.relaxation import relaxed_guess as relaxed_guess
from lieswarm.guesses.repair import separate_paths as separate_paths
from lieswarm.guesses.roundabouts import roundabout_guess as roundabout_guess
