""":func:`load_study`: read and validate a whole study file before anything runs, and
report every mistake at once, each with the file, the key path, the value and the rule.
The file's keys are documented in docs/studies.md.
"""

from __future__ import annotations

import stat
import tomllib
from pathlib import Path

from tolstack import validation as check
from tolstack.columns import parameter_column
from tolstack.dynamics.channels import trace_channels
from tolstack.dynamics.kernel_run import BACKENDS
from tolstack.results.storage import simulation_digest
from tolstack.study.definition import Study
from tolstack.study.file.analyses import read_analyses
from tolstack.study.file.drive import read_drive
from tolstack.study.file.errors import Errors, StudyError, subtable
from tolstack.study.file.experiments import read_experiments
from tolstack.study.file.inputs import read_inputs
from tolstack.study.file.operating import read_operating
from tolstack.study.file.sampling import read_correlations, read_sampling
from tolstack.study.file.size import check_class_size, check_sampled_backlash, check_size

MAX_STUDY_BYTES = 2**20  # 1 MiB: the longest shipped study file is a few kB
_TOP = (
    "name",
    "description",
    "drive",
    "inputs",
    "experiments",
    "sampling",
    "run",
    "outputs",
    "analyses",
    "operating",
)


def load_study(path) -> Study:
    """Read and validate a study file; raise :class:`StudyError` listing every mistake.

    Everything is checked before anything runs: types, ranges, names, the train's rules
    at the ends of each sampled band, the backlash the tolerances can give, the timing
    of the experiments, the outputs and specs, and the size of the run.
    """
    path = Path(check.path("path", path))
    raw = read_study_bytes(path)
    errors = Errors(path)
    try:
        doc = tomllib.loads(raw.decode())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise StudyError(f"{path}: not a TOML file (UTF-8): {exc}") from None
    for key in doc:
        if key not in _TOP:
            errors.add(key, doc[key], f"unknown key; known: {', '.join(_TOP)}")
    name = doc.get("name", path.stem)
    if not isinstance(name, str) or not name.strip():
        errors.add("name", name, "must be a non-empty string")
    if not isinstance(doc.get("description", ""), str):
        errors.add("description", doc["description"], "must be a string")
    chain, train, drive_written, given = read_drive(doc.get("drive", {}), errors)
    chain, parameters, written = read_inputs(
        doc.get("inputs", {}), chain, train, drive_written, errors
    )
    operating = read_operating(doc.get("operating", []), chain, errors)
    experiments, measures = read_experiments(doc.get("experiments", []), train, errors)
    sampling, correlation = read_sampling(doc.get("sampling", {}), errors)
    run = subtable(
        doc.get("run", {}),
        "run",
        ("chunk", "step", "step_tolerance", "allow_large", "backend", "locate_events"),
        errors,
    )
    allow_large = run.get("allow_large", False)
    if not isinstance(allow_large, bool):
        errors.add("run.allow_large", allow_large, "must be true or false")
    chunk = errors.integer("run.chunk", run.get("chunk", 32), 1)
    step, step_tolerance = read_step(run, errors)
    backend = run.get("backend", "cpu")
    if not isinstance(backend, str) or backend not in BACKENDS:
        errors.add("run.backend", backend, f"must be one of {', '.join(BACKENDS)}")
    locate_events = run.get("locate_events", False)
    if not isinstance(locate_events, bool):
        errors.add("run.locate_events", locate_events, "must be true or false")
    elif locate_events and backend == "cuda":
        errors.add(
            "run.locate_events",
            locate_events,
            'needs backend = "cpu" (the CUDA kernel does not locate the events)',
        )
    outputs = subtable(doc.get("outputs", {}), "outputs", ("traces", "trace_realizations"), errors)
    traces = errors.listof("outputs.traces", outputs.get("traces", []), 'channels, e.g. ["theta5"]')
    known = trace_channels(train.stages)
    for i, channel in enumerate(traces):
        if not isinstance(channel, str) or channel not in known:
            rule = f"must be a channel of the drive: {', '.join(known)}"
            errors.add(f"outputs.traces[{i}]", channel, rule)
    trace_realizations = errors.integer(
        "outputs.trace_realizations", outputs.get("trace_realizations", 0), 0
    )
    analyses, classes_written = read_analyses(
        doc.get("analyses", {}), chain, written, measures, sampling["method"], errors
    )
    columns = [f"{n}_um" for n in chain.tolerance_names()]
    columns += [parameter_column(f, train.elements[f][i]) for f, i in parameters]
    correlations = read_correlations(correlation, columns, sampling["method"], errors)
    errors.raise_any()
    study = Study(
        path=path,
        digest=simulation_digest(doc),
        name=name,
        chain=chain,
        train=train,
        parameters=parameters,
        experiments=tuple(experiments),
        chunk=chunk,
        step=step,
        step_tolerance=step_tolerance,
        backend=backend,
        locate_events=locate_events is True,
        traces=tuple(traces),
        trace_realizations=trace_realizations,
        analyses=analyses,
        given=given,
        correlations=correlations,
        operating=operating,
        **sampling,
    )
    check_size(study, errors, allow_large is True)
    errors.raise_any()
    check_class_size(study, errors)
    check_sampled_backlash(study, written, classes_written, errors)
    errors.raise_any()
    errors.warn_unusual()
    return study


def read_study_bytes(path: Path) -> bytes:
    """The bytes of the study file ``path``, refused (:class:`StudyError`) before it is
    read whole when it is not a regular file (a folder, a device such as /dev/zero, a
    pipe) or holds more than :data:`MAX_STUDY_BYTES`."""
    too_long = f"{path}: more than {MAX_STUDY_BYTES // 2**20} MiB: not a study file."
    try:
        info = path.stat()
        if stat.S_ISDIR(info.st_mode):
            raise StudyError(f"{path}: a folder, not a study file.")
        if not stat.S_ISREG(info.st_mode):
            raise StudyError(f"{path}: not a regular file (a device, a pipe or a socket).")
        if info.st_size > MAX_STUDY_BYTES:
            raise StudyError(too_long)
        with path.open("rb") as handle:
            raw = handle.read(MAX_STUDY_BYTES + 1)
    except FileNotFoundError:
        raise StudyError(f"{path}: no such study file.") from None
    except OSError as exc:
        raise StudyError(f"{path}: cannot be read ({exc.strerror}).") from None
    if len(raw) > MAX_STUDY_BYTES:  # grown since its size was read
        raise StudyError(too_long)
    return raw


def read_step(run: dict, errors) -> tuple:
    """``[run] step`` (None when left out, "auto" or seconds) and ``step_tolerance``."""
    step = run.get("step")
    if step is not None and step != "auto":
        if isinstance(step, bool) or not isinstance(step, int | float) or not step > 0:
            errors.add("run.step", step, 'must be "auto" or a step in seconds > 0')
            step = None
        else:
            step = float(step)
    tolerance = run.get("step_tolerance", 1e-3)
    if "step_tolerance" in run and step != "auto":
        errors.add("run.step_tolerance", tolerance, 'is read only with step = "auto"')
    elif isinstance(tolerance, bool) or not isinstance(tolerance, int | float):
        errors.add("run.step_tolerance", tolerance, "must be a number in (0, 1)")
    elif not 0 < tolerance < 1:
        errors.add("run.step_tolerance", tolerance, "must be a number in (0, 1)")
    return step, float(tolerance) if isinstance(tolerance, int | float) else 1e-3
