"""The direct method's NLP: solver settings, progress and time limits, the transcriptions and their cache."""
