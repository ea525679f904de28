"""The experiment tool behind results/: Table I's protocol and its studies, end to end and
resumable, and the stages of pre-registered result folders.

Modules: ``studies`` (the models, from TOML), ``protocol`` (every setting of a run),
``recipes`` (settings from TOML, checked as the flags are), ``provenance`` (manifest, commit,
machine, budget), ``configs`` (each training's configuration, resolved as bilateral-train
resolves it), ``runs`` (trainings on disk), ``schedule`` (the train stage), ``stages`` (collect,
select, eval, ensemble, attribution), ``report`` and ``report_sections``, ``folder`` (result
folders), ``cli``. Library code raises ExperimentError; only the command lines turn it into
exit status 2."""


class ExperimentError(Exception):
    """Input an experiment cannot run with; the message names the file, flag or field."""
