"""The hidden-order testbed: partner strategies that the state does not show.

Orders (onion or tomato soup) are seen by the partner only, who signals each in its class's
convention; the cook must read the signal with the right convention (:mod:`.partners`, :mod:`.cooks`).
``mesh run hidden-train`` trains the responses and controls, ``mesh run hidden-eval`` evaluates.
"""
