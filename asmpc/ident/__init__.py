"""System identification of the decoupled AUV models from field logs (thesis App. C; SPEC §11).

Offline (numpy; matplotlib for the plot): ``asmpc-identify`` (asmpc.cli.identify_main) runs
:func:`asmpc.ident.identify.identify`. One module per concept:

- :mod:`.log`: reading and refusing CSV logs; :mod:`.regressors`: the identification forms
  (C.15)–(C.18) and the rows y = H θ; :mod:`.prefilter`: the low-pass applied alike to y and H;
- :mod:`.least_squares`: batch and moving-window least squares (C.22), standard errors, the
  excitation checks; :mod:`.kalman`: the Kalman filter on constant parameters (on-board API);
- :mod:`.validate`: free-run validation and the fit index J (C.4); :mod:`.physical`: the physical
  coefficients (Table C.2); :mod:`.output`: the TOML written; :mod:`.synthetic`: synthetic logs.

The workflow, log format and output: docs/identification.md.
"""
