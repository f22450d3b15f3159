"""Learning controllers: a neural network (:mod:`.neural`, dissertation ch. 7) and an adaptive
fuzzy system (:mod:`.fuzzy`, dissertation ch. 8), with their shared pieces in :mod:`.common`."""
