"""The paper's experiments as commands: the study specs, collecting runs, recommending bodies,
the claims tables, figures and reports (``coil reproduce``)."""
