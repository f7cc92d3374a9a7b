"""The clinician's view: a local web page of what the hand has learned, live from a run or from its log."""
