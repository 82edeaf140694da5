"""The exploration of homotopy classes: many initial guesses, one local optimum each."""

from lieswarm.explore.core import DEFAULT_REFINE_WITHIN as DEFAULT_REFINE_WITHIN
from lieswarm.explore.core import EXPLORE_MAX_ITERATIONS as EXPLORE_MAX_ITERATIONS
from lieswarm.explore.core import EXPLORE_TIME_FLOOR as EXPLORE_TIME_FLOOR
from lieswarm.explore.core import EXPLORE_TIME_PACE as EXPLORE_TIME_PACE
from lieswarm.explore.core import PATTERN_ORDERS as PATTERN_ORDERS
from lieswarm.explore.core import POLISH_LIMIT as POLISH_LIMIT
from lieswarm.explore.core import POLISH_PATIENCE as POLISH_PATIENCE
from lieswarm.explore.core import POLISH_PER_BASE as POLISH_PER_BASE
from lieswarm.explore.core import POLISH_RELAXATION_ITERATIONS as POLISH_RELAXATION_ITERATIONS
from lieswarm.explore.core import RANDOM_TRIES as RANDOM_TRIES
from lieswarm.explore.core import REFINE_FLOOR as REFINE_FLOOR
from lieswarm.explore.core import REFINE_SAFETY as REFINE_SAFETY
from lieswarm.explore.core import SEED as SEED
from lieswarm.explore.core import Exploration as Exploration
from lieswarm.explore.core import Optimum as Optimum
from lieswarm.explore.core import default_exploration as default_exploration
from lieswarm.explore.core import exploration_guesses as exploration_guesses
from lieswarm.explore.core import explore as explore
from lieswarm.explore.core import natural_sides as natural_sides
from lieswarm.explore.core import plain_guess as plain_guess
from lieswarm.explore.core import planning_orders as planning_orders
from lieswarm.explore.core import ranked_patterns as ranked_patterns
from lieswarm.explore.core import side_patterns as side_patterns
from lieswarm.explore.core import sided_guess as sided_guess
from lieswarm.explore.core import single_solve_guess as single_solve_guess
from lieswarm.explore.core import solution_sides as solution_sides
