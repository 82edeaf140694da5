"""The exploration of homotopy classes: many initial guesses, one local optimum each."""

from lieswarm.explore.core import Exploration as Exploration
from lieswarm.explore.core import Optimum as Optimum
from lieswarm.explore.core import default_exploration as default_exploration
from lieswarm.explore.core import exploration_guesses as exploration_guesses
from lieswarm.explore.core import explore as explore
