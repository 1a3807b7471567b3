"""The machine specs shipped with the package (data only; installed as ``ioi_fsm.specs``)."""
