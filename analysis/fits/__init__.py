"""Statistical fits: the regressions of Section 4 and the failure envelopes."""
