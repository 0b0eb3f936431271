"""The optimal control problem: the transcription interface and its direct methods.

``transcription`` says what the receding-horizon controller needs from a direct method;
``problem`` holds the method-independent data (bounds, weights, the solved plan's
protocol); ``qp`` solves dense QPs with a verified answer; ``rbf_galerkin`` is the
paper's RBF-Galerkin method (the default). May import ``patient`` and ``errors`` only.
"""
