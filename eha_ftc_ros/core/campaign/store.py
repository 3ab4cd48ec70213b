"""The results directory of a campaign: Parquet parts written as batches finish, one table at the end.

    DIR/spec.yaml        the normalised spec (with its sha256 in DIR/campaign.json)
    DIR/parts/*.parquet  one file per finished batch (a kill loses only the batches in flight)
    DIR/runs.parquet     every run, one row each, sorted by index (parts merged into it at the end)

Every file is written to a temporary name in the same folder and renamed, so a reader never sees
a half-written file.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
import time
import uuid
from pathlib import Path
from typing import Iterable

import pyarrow as pa
import pyarrow.parquet as pq
import yaml

from ..params import ConfigError, load_yaml
from .run import columns
from .spec import CampaignSpec

TABLE = "runs.parquet"
#: message prefix of the rows of a lost task (execute.LOST_TASK)
LOST_TASK = "task failed"
PARTS = "parts"
_ARROW = {"float": pa.float64(), "int": pa.int64(), "bool": pa.bool_(), "str": pa.string(),
          "list_int": pa.list_(pa.int64())}


def is_lost_task(status, message) -> bool:
    """A row of a lost task (its worker died): no result of the run; ``--resume`` runs it again."""
    return status == "error" and str(message or "").startswith(LOST_TASK + ":")


def schema(spec: CampaignSpec) -> pa.Schema:
    """The Arrow schema of the campaign table (columns of run.columns)."""
    return pa.schema([(c, _ARROW[t]) for c, t in columns(spec)],
                     metadata={"campaign": spec.name, "spec_sha256": spec.hash()})


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_table(path: Path, table: pa.Table) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        pq.write_table(table, tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def config_fingerprint(config_dir: str | Path) -> str:
    """sha256 of the configuration files a run depends on (every top-level *.yaml of ``config_dir``:
    plant, estimator, controller, gains, envelope, uncertainty).  The spec hash does not cover them: a
    --resume or a rerun with another --config-dir mixed, or compared, runs of two configurations."""
    h = hashlib.sha256()
    for p in sorted(Path(config_dir).glob("*.yaml")):
        h.update(p.name.encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()


def conform(t: pa.Table, target: pa.Schema) -> pa.Table:
    """``t`` with the columns of ``target``, in its order: a column the table lacks (a table written
    before the column existed, resumed with a newer version) is null.  Before, a plain cast refused
    such a table: --resume ended in "field names are not matching" and 3,000 characters of names."""
    cols = [t.column(f.name).cast(f.type) if f.name in t.column_names else pa.nulls(t.num_rows, f.type)
            for f in target]
    return pa.Table.from_arrays(cols, schema=target)


def rows_to_table(spec: CampaignSpec, rows: list[dict]) -> pa.Table:
    return pa.Table.from_pylist(rows, schema=schema(spec))


class ResultDir:
    """A campaign's output directory (see the module docstring)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    @property
    def table_path(self) -> Path:
        return self.path / TABLE

    def has_results(self) -> bool:
        return self.table_path.exists() or any((self.path / PARTS).glob("*.parquet"))

    def check(self, spec: CampaignSpec, resume: bool) -> None:
        """Refuse (ConfigError) a directory that holds another campaign, or results without
        ``resume``; writes nothing (see :meth:`start`)."""
        meta = self.path / "campaign.json"
        if meta.exists():
            try:
                old = json.loads(meta.read_text()).get("spec_sha256")
            except (OSError, ValueError):
                old = None
            if old != spec.hash():
                raise ConfigError(f"{self.path} holds the results of another campaign spec (use another --out)")
            self.check_config(spec)
        if self.has_results() and not resume:
            raise ConfigError(f"{self.path} already holds results: pass --resume to continue, or use another --out")

    def meta(self) -> dict:
        """campaign.json ({} when absent or unreadable)."""
        try:
            d = json.loads((self.path / "campaign.json").read_text())
        except (OSError, ValueError):
            return {}
        return d if isinstance(d, dict) else {}

    def check_config(self, spec: CampaignSpec) -> None:
        """Refuse (ConfigError) a configuration directory whose files differ from the campaign's."""
        m = self.meta()
        want = m.get("config_sha256")
        if want and want != config_fingerprint(spec.config_dir):
            where = m.get("config_dir") or "the package's config/"
            raise ConfigError(f"{self.path} was run with another configuration ({where}; its *.yaml files differ from "
                              f"those of {spec.config_dir}): pass --config-dir {where}, or use another --out")

    def start(self, spec: CampaignSpec, resume: bool) -> None:
        """Claim the directory for ``spec`` (after :meth:`check`): spec.yaml and campaign.json."""
        self.check(spec, resume)
        meta = self.path / "campaign.json"
        self.path.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(self.path / "spec.yaml", yaml.safe_dump(spec.doc, sort_keys=False).encode())
        atomic_write_bytes(meta, (json.dumps({"campaign": spec.name, "spec_sha256": spec.hash(), "runs": spec.runs,
                                              "config_dir": (str(Path(spec.config_dir_arg).resolve())
                                                             if spec.config_dir_arg else None),
                                              "config_sha256": config_fingerprint(spec.config_dir)},
                                             indent=2) + "\n").encode())

    def write_part(self, spec: CampaignSpec, rows: list[dict]) -> Path:
        """One finished batch as its own Parquet file, named so that the names sort in the order the
        parts were written (``read``: the last written row of an index wins; named by first index and a
        random suffix, a lost task's error rows could win over the rows of its re-run)."""
        first = min(r["index"] for r in rows)
        p = self.path / PARTS / f"part-{time.time_ns():020d}-{first:08d}-{len(rows)}-{uuid.uuid4().hex[:8]}.parquet"
        atomic_write_table(p, rows_to_table(spec, rows))
        return p

    def _tables(self) -> Iterable[pa.Table]:
        paths = ([self.table_path] if self.table_path.exists() else []) + sorted((self.path / PARTS).glob("*.parquet"))
        for p in paths:
            try:
                yield pq.read_table(p)
            except (pa.ArrowException, OSError) as exc:  # damaged or not Parquet: one line, not a traceback
                raise ConfigError(f"{p}: not a readable campaign table ({' '.join(str(exc).split())[:200]})") from None

    def read(self) -> pa.Table:
        """Every run recorded so far (table + parts), one row per index (the last written wins)."""
        tables = list(self._tables())
        if not tables:
            raise ConfigError(f"{self.path}: no campaign results ({TABLE} or {PARTS}/) found")
        t = pa.concat_tables(tables, promote_options="default")
        idx = t.column("index").to_pylist()
        last = {i: k for k, i in enumerate(idx)}
        keep = sorted(last.values(), key=lambda k: idx[k])
        return t.take(keep)

    def done_indices(self) -> set:
        """The indices recorded with a result of the run: every row but those of lost tasks (worker
        died; message LOST_TASK...), which ``--resume`` runs again -- before, they stayed errors for good."""
        if not self.has_results():
            return set()
        t = self.read()  # a damaged table: ConfigError, not "nothing done"
        return {i for i, s, m in zip(t.column("index").to_pylist(), t.column("status").to_pylist(),
                                     t.column("message").to_pylist())
                if not is_lost_task(s, m)}

    def consolidate(self, spec: CampaignSpec | None = None) -> pa.Table:
        """Merge the parts into runs.parquet (atomically), then remove the parts."""
        t = self.read()
        if spec is not None:
            t = conform(t, schema(spec))
        parts = sorted((self.path / PARTS).glob("*.parquet"))
        atomic_write_table(self.table_path, t)
        for p in parts:
            p.unlink(missing_ok=True)
        return t

    def spec(self, config_dir: str | Path | None = None) -> CampaignSpec:
        p = self.path / "spec.yaml"
        if not p.exists():
            raise ConfigError(f"{self.path}: no spec.yaml (not a campaign directory)")
        return CampaignSpec(load_yaml(p), str(p), None, config_dir)
