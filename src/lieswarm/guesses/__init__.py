"""Initial guesses for the direct solver: geodesics, detours, roundabouts, repairs, moves and relaxation."""
