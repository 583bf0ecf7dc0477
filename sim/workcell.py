"""The simulated cell for hardware-free tests: captures, tables and models, each made once.

A :class:`Workcell` wraps a cell file and an object set. Every capture goes
through :func:`sim.cell.capture` (place, render, sense), is written as a
one-image BOP dataset (:func:`sim.output.write_scene`) and read back with
:class:`texrel.dataset.BopDataset`, so a test sees exactly what a dataset on
disk holds, whether the capture was just rendered or came from the cache.
The cache is keyed by every argument, the cell and objects as loaded and
the code version (a hash of the ``texrel`` and ``sim`` sources): in memory
for the session, and in a folder (pytest's cache directory) across sessions.
A model is trained the way ``texrel generate`` and ``texrel train`` do it,
and cached the same way.

The pytest plugin (:mod:`sim.pytest_plugin`) gives it as the ``workcell``
fixture; ``docs/testing.md`` shows its use.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from sim.cell import capture as shoot
from sim.cell import check_lighting
from sim.config import load_cell
from sim.objects import load_objects
from sim.output import write_scene
from sim.placement.physics import Placer
from sim.render import BACKENDS, create_renderer
from sim.scenario import check_layout, load_scenario
from sim.version import code_version
from texrel.capture import Capture, GroundTruth
from texrel.dataset import BopDataset
from texrel.errors import TexrelError
from texrel.front_end import Settings
from texrel.harness.checks import ObjectModel, read_models
from texrel.recognize import Model, load_model

__all__ = ["SCENES", "Table", "Workcell", "code_version"]

SCENES = Path(__file__).resolve().parents[1] / "scenes"  # the default cell, objects and tables


@dataclass(frozen=True, eq=False)
class Table:
    """A capture of the cell and its ground truth, as read from ``folder`` (a
    BOP dataset of one image); unpacks as ``capture, truth``."""

    capture: Capture
    truth: GroundTruth
    folder: Path

    def __iter__(self):
        return iter((self.capture, self.truth))

    @cached_property
    def models(self) -> dict[int, ObjectModel]:
        """The models of the objects on the table, keyed by obj_id."""
        return read_models(self.folder / "models")


def _ids(objects) -> tuple[int, ...]:
    ids = tuple(objects)
    if any(isinstance(i, bool) or not isinstance(i, int | np.integer) for i in ids):
        raise TexrelError(f"objects must be a list of obj_ids (integers), got {list(ids)!r}")
    return tuple(int(i) for i in ids)


def _seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise TexrelError(f"seed must be an integer >= 0, got {seed!r}")
    return int(seed)


class Workcell:
    """The cell of ``scene`` with the objects of ``objects``.

    Parameters
    ----------
    scene, objects : str or Path
        The cell and object-set TOML files.
    scenarios : str or Path
        The folder of scenario files (``<name>.toml``).
    cache : str or Path, optional
        Folder of the disk cache; None keeps captures in a temporary folder
        removed by :meth:`close`.

    Attributes
    ----------
    rendered, from_disk, from_memory : int
        Captures rendered, read from the disk cache and reused in memory.
    trained : int
        Models trained (not read from the cache).
    """

    def __init__(self, scene, objects, scenarios, cache=None):
        self.scene, self.objects_file = Path(scene), Path(objects)
        self.cell = load_cell(scene)
        self.objects = load_objects(objects)
        self.scenarios = Path(scenarios)
        self._temp = None if cache is not None else tempfile.mkdtemp(prefix="texrel-")
        self.cache = Path(cache if cache is not None else self._temp)
        self.rendered = self.from_disk = self.from_memory = self.trained = 0
        self._memory: dict[str, Table] = {}
        self._renderers: dict = {}
        self._placer: Placer | None = None

    def close(self) -> None:
        """Release the physics session and any temporary folder."""
        if self._placer is not None:
            self._placer.close()
            self._placer = None
        if self._temp is not None:
            shutil.rmtree(self._temp, ignore_errors=True)
            self._temp = None

    def __enter__(self) -> Workcell:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _key(self, **args) -> str:
        """The cache key of a request: its arguments, the cell and objects as
        loaded (every value of their specs) and the code version."""
        specs = [repr(self.objects.get(i)) for i in args.get("objects", ())]
        text = json.dumps(
            {"args": args, "cell": repr(self.cell), "specs": specs, "code": code_version()},
            sort_keys=True,
            default=repr,
        )
        return hashlib.sha256(text.encode()).hexdigest()[:24]

    def capture(self, objects, lighting=None, seed: int = 0, backend: str = "raycast") -> Table:
        """The cell with ``objects`` placed by the seeded placement; see :meth:`table`."""
        return self.table(objects, lighting, seed, backend)

    def table(
        self,
        objects,
        lighting: str | None = None,
        seed: int = 0,
        backend: str = "raycast",
        layout: str = "separated",
        at=None,
        off=(),
        vibrating=None,
    ) -> Table:
        """Place, render and sense a table of objects (once for these arguments).

        Parameters
        ----------
        objects : sequence of int
            obj_ids of the set (may be empty: an empty table).
        lighting : str, optional
            A lighting preset of the cell (default its first).
        seed : int
            Seeds the placement and the sensors' noise.
        backend : str
            A renderer of :data:`sim.render.BACKENDS`.
        layout : str
            One of :data:`sim.placement.layouts.LAYOUTS`.
        at : sequence of (x, y, yaw) or None, optional
            Given spots (see :func:`sim.placement.layouts.place_table`).
        off : sequence of str
            Kinects switched off; ``vibrating``: exactly the Kinects that vibrate.

        Returns
        -------
        Table
        """
        ids, seed = _ids(objects), _seed(seed)
        specs = [self.objects.get(i) for i in ids]
        lighting = lighting if lighting is not None else next(iter(self.cell.lighting))
        check_lighting(self.cell, [lighting])
        if backend not in BACKENDS:
            raise TexrelError(f"unknown backend {backend!r}; choose from {list(BACKENDS)}")
        check_layout(layout)
        at = None if at is None else tuple(None if a is None else tuple(map(float, a)) for a in at)
        cell = self.cell.with_kinects(tuple(off), None if vibrating is None else tuple(vibrating))
        key = self._key(
            kind="table", objects=ids, lighting=lighting, seed=seed, backend=backend,
            layout=layout, at=at, off=sorted(off),
            vibrating=None if vibrating is None else sorted(vibrating),
        )  # fmt: skip
        if key in self._memory:
            self.from_memory += 1
            return self._memory[key]
        folder = self.cache / "captures" / key
        if (folder / "test").is_dir():
            self.from_disk += 1
        else:
            if self._placer is None:
                self._placer = Placer()
            if backend not in self._renderers:
                self._renderers[backend] = create_renderer(backend)
            rng = np.random.default_rng(seed)
            renderer = self._renderers[backend]
            shot = shoot(cell, specs, lighting, renderer, rng, self._placer, at, layout)
            _publish(folder, lambda tmp: write_scene(tmp, self.objects, shot))
            self.rendered += 1
        sample = BopDataset(folder, "test").read(0, 0)
        table = Table(sample.capture, sample.truth, folder)
        self._memory[key] = table
        return table

    def scenario(self, name: str) -> Table:
        """The table of scenario ``name`` (a file ``<scenarios>/<name>.toml``, or a path)."""
        path = Path(name) if str(name).endswith(".toml") else self.scenarios / f"{name}.toml"
        if not path.is_file():
            have = sorted(p.stem for p in self.scenarios.glob("*.toml"))
            raise TexrelError(f"no scenario {name!r}: {path} is missing (scenarios: {have})")
        s = load_scenario(path, self.cell, self.objects)
        return self.table(
            list(s.obj_ids), s.lighting, s.seed, s.backend, s.layout, s.at, s.off, s.vibrating
        )

    def train(
        self,
        objects,
        samples: int | None = None,
        lighting=None,
        seed: int = 0,
        backend: str = "raycast",
        settings: Settings | None = None,
    ) -> Model:
        """A model of ``objects`` trained on single-object samples of the cell,
        as ``texrel generate`` and ``texrel train`` make it (once for these arguments).

        Parameters
        ----------
        objects : sequence of int
            obj_ids to learn (at least one).
        samples : int, optional
            Samples per object, a multiple of the presets (default two per preset).
        lighting : sequence of str, optional
            Presets to train under (default all of the cell's).
        seed : int
        backend : str
        settings : Settings, optional
            Recognition settings (default the project's).

        Returns
        -------
        Model
            With the training references pose estimation needs.
        """
        from sim.generate.plan import GenerateConfig
        from sim.generate.run import generate
        from texrel.training import extract_features, train

        ids, seed = _ids(objects), _seed(seed)
        if not ids:
            raise TexrelError("train: objects is empty; name at least one obj_id")
        presets = check_lighting(self.cell, lighting or list(self.cell.lighting))
        samples = 2 * len(presets) if samples is None else samples
        settings = settings or Settings()
        config = GenerateConfig(
            str(self.scene), str(self.objects_file), "objects", seed, presets, backend,
            samples=samples, subset=ids,
        )  # fmt: skip
        key = self._key(kind="model", objects=ids, config=config, settings=settings.to_dict())
        folder = self.cache / "models" / key
        if (folder / "model.npz").is_file():
            return load_model(folder / "model.npz")

        def make(tmp: Path) -> None:
            generate(config, tmp / "data", log=lambda line: None)
            data = BopDataset(tmp / "data", "train")
            feats = extract_features(data, settings, keep_clouds=True)
            model = train(feats["X"], feats["y"], settings, seed, feats["clouds"], feats["poses"])
            model.save(tmp / "model.npz")

        _publish(folder, make)
        self.trained += 1
        return load_model(folder / "model.npz")


def _publish(folder: Path, make) -> None:
    """Make a cache entry in a staging folder and rename it into place, so a
    reader never sees half an entry; when another process got there first,
    its entry stays."""
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}."))
    try:
        make(tmp)
        try:
            os.rename(tmp, folder)
        except OSError:
            if not folder.is_dir():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
