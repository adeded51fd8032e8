"""mhmr's experiment side, without ROS: the batch engine (``batch``, ``episode``),
studies (``study_spec``, ``study``, ``claims``, ``study_report``), statistics,
plots and reports. The ``mhmr`` command (mhmr_bringup) imports from here."""
