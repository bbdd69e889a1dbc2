"""A measured beam: frequency responses in, an updated case out (``smartbeam identify``, issue 13).

    frf        the FRF data type and its readers (UFF58 via pyuff, the FRF CSV, time records -> H1)
    identify   modes, damping, residues and residual terms (LSCF poles by sdypy-ema, variable projection)
    response   the FRFs of a case's FE model in the measurement's channels
    update     the case's uncertain parameters fitted to the identified modes; the updated case file
    report     identification.json, identification.md and its figures
    command    the command line: add_parser(subparsers), run(args)
    synthetic  a perturbed beam's FRFs through a rig's imperfections (tests, benchmark, example)

Data flow one way: measurement -> FRF -> Identification -> Update (a Case) -> files.
"""
