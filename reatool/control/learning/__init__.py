"""Learning controllers: a neural network (:mod:`.neural`, seed ch. 7) and an adaptive
fuzzy system (:mod:`.fuzzy`, seed ch. 8), with their shared pieces in :mod:`.common`."""
