"""teleadapt: adaptive bilateral teleoperation of uncertain manipulators.

The public API, for ``import teleadapt as ta``::

    import teleadapt as ta
    sc = ta.load_scenario(ta.builtin_scenario("free_motion"))    # or a path to your own TOML file
    result = ta.simulate(sc, "proposed", duration=0.5)          # a ta.Result; duration [s]
    ta.summary(result)["rms_position_error"]                   # [m] (the task's unit)
    robot = ta.load_robot("two_link_planar")                    # NumPy M(q), C(q, qd), G(q), fk(q), ...
    assert ta.check_model(robot).ok

=====================  ====================================================================
name                   what it is (where it lives)
=====================  ====================================================================
``load_scenario``      read and validate a scenario file (:mod:`teleadapt.scenarios.schema`)
``parse_scenario``     validate a scenario given as a parsed TOML document (same)
``builtin_scenario``   path of a built-in scenario by name (:mod:`teleadapt.scenarios.catalog`)
``Scenario``           a validated scenario (:mod:`teleadapt.scenarios.schema`)
``ScenarioError``      a bad scenario field, named by its dotted path (same)
``simulate``           run a scenario under one controller (:mod:`teleadapt.sim.run`)
``Result``             the recorded signals of one run (:mod:`teleadapt.sim.result`)
``SimulationError``    a run that cannot continue (:mod:`teleadapt.sim.closed_loop`)
``summary``            every metric of one run, JSON-ready (:mod:`teleadapt.analysis.metrics`)
``load_robot``         compile a robot into NumPy functions (:func:`teleadapt.robot.load_model`)
``check_model``        check a compiled robot's identities (:mod:`teleadapt.check`)
``resolve_scenario``   derive a scenario's start pose and initial estimates, checked (:mod:`teleadapt.sim.build`)
``build_sampled``      a sampled scenario's plants and real-time controllers (same)
``as_sampled``         a continuous scenario as its 1 kHz counterpart (:mod:`teleadapt.fast.engine`)
``Plant``              a true robot with its operator or environment and sensors (:mod:`teleadapt.sim.plant`)
``IdealChannel``,      what each side receives of the other and when: at once, one sample later, or
``OneSampleChannel``,  over a network with delay, jitter and loss (:mod:`teleadapt.sim.channel`)
``NetworkChannel``
``Measurement``,       a side's own sensor readings; what it sends its peer (:mod:`teleadapt.sim.signals`)
``Message``
``SampledPEB``         the real-time controller: ``init`` / ``step`` / ``message`` (:mod:`teleadapt.control.sampled`)
``SampledController``  what a controller offers an engine; yours too (:mod:`teleadapt.control.protocol`)
``SideContext``        what ``simulate`` tells a factory of your own controller about its side (same)
``Diagnosable``,       a controller that reports ``s``, ``V`` and estimates on the true state (same)
``Diagnostics``,
``TrueSample``
``TruePlant``          what an engine needs of a true robot (:mod:`teleadapt.sim.plant`)
``__version__``        the installed distribution's version
=====================  ====================================================================

Every name is imported on first use (PEP 562), so ``import teleadapt`` loads neither NumPy, SymPy,
SciPy nor Numba.  Units are SI throughout (time [s], joint angles [rad], task positions [m] — [px] for a
camera's image space — forces [N]).
"""

#: Public name -> ``(module, attribute)`` it is loaded from on first access.
_API = {
    "load_scenario": ("teleadapt.scenarios.schema", "load_scenario"),
    "parse_scenario": ("teleadapt.scenarios.schema", "parse_scenario"),
    "Scenario": ("teleadapt.scenarios.schema", "Scenario"),
    "ScenarioError": ("teleadapt.scenarios.schema", "ScenarioError"),
    "builtin_scenario": ("teleadapt.scenarios.catalog", "builtin_path"),
    "simulate": ("teleadapt.sim.run", "simulate"),
    "Result": ("teleadapt.sim.result", "Result"),
    "SimulationError": ("teleadapt.sim.closed_loop", "SimulationError"),
    "summary": ("teleadapt.analysis.metrics", "summary"),
    "load_robot": ("teleadapt.robot", "load_model"),
    "check_model": ("teleadapt.check", "check_model"),
    "resolve_scenario": ("teleadapt.sim.build", "resolve_scenario"),
    "build_sampled": ("teleadapt.sim.build", "build_sampled"),
    "as_sampled": ("teleadapt.fast.engine", "as_sampled"),
    "Plant": ("teleadapt.sim.plant", "Plant"),
    "IdealChannel": ("teleadapt.sim.channel", "IdealChannel"),
    "OneSampleChannel": ("teleadapt.sim.channel", "OneSampleChannel"),
    "NetworkChannel": ("teleadapt.sim.channel", "NetworkChannel"),
    "Measurement": ("teleadapt.sim.signals", "Measurement"),
    "Message": ("teleadapt.sim.signals", "Message"),
    "SampledPEB": ("teleadapt.control.sampled", "SampledPEB"),
    "SampledController": ("teleadapt.control.protocol", "SampledController"),
    "SideContext": ("teleadapt.control.protocol", "SideContext"),
    "Diagnosable": ("teleadapt.control.protocol", "Diagnosable"),
    "Diagnostics": ("teleadapt.control.protocol", "Diagnostics"),
    "TrueSample": ("teleadapt.control.protocol", "TrueSample"),
    "TruePlant": ("teleadapt.sim.plant", "TruePlant"),
}

__all__ = sorted(_API) + ["__version__"]


def _version() -> str:
    from importlib import metadata

    try:
        return metadata.version("teleadapt")
    except metadata.PackageNotFoundError:  # a source tree that is not installed
        return "0+unknown"


def __getattr__(name: str):
    if name in _API:
        import importlib

        module, attr = _API[name]
        value = getattr(importlib.import_module(module), attr)
    elif name == "__version__":
        value = _version()
    else:
        raise AttributeError(f"module 'teleadapt' has no attribute {name!r}")
    globals()[name] = value  # later lookups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
