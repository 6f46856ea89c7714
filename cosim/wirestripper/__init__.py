"""The wire stripper of a power-distribution live-line robot, as an application on the cosim engine:
its force controllers (:mod:`.controllers`, :mod:`.baselines`), its analysis — the stripping metrics
and figures (:mod:`.analysis`, :mod:`.metrics`, :mod:`.plots`) —, the paper's controller comparison
(:mod:`.study`, ``cosim compare``) and the monolithic reference of the coupled plant
(:mod:`.reference`). The plant itself is the three FMUs built from ``models_src/``.

Found by the engine through the ``cosim.applications`` entry point; importing it registers the
blocks, the analysis and the HTML page of a comparison folder."""

from . import analysis, baselines, controllers, report_page  # noqa: F401  (register the blocks, the analysis,
# and the page of a comparison folder)


def compare(scenario, *args, **kwargs):
    """Every force controller on n seeded cables: :func:`cosim.wirestripper.study.compare` (also
    ``cosim.compare``)."""
    from .study import compare as _compare

    return _compare(scenario, *args, **kwargs)


def add_commands(sub) -> None:
    """The application's commands on the cosim command line."""
    from .study import add_command
    from .tuning import add_command as add_tune_command

    add_command(sub)
    add_tune_command(sub)
