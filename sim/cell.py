"""The cell: its geometry checked, and its sensors' output (paper §III-B, Fig. 1b).

:func:`check_cell` reports, for a loaded :class:`~sim.cell_spec.CellSpec`, each
sensor's distance and viewing angle, the workspace the three RGBD cameras
share within the robot's reach, whether the colour checker is usable:
fully in view of every camera, facing it, and off the workspace, and how far
apart the units' calibrations put the workspace.
:func:`sense` turns clean renderings of each unit's true geometry into the
:class:`~texrel.capture.Capture` the cell's sensors would deliver (with the
calibrated geometry a real cell would know), with its
:class:`~texrel.capture.GroundTruth`;
:func:`capture` is the one path from objects to that capture: it places
(physics), renders every camera (or those of the sensors chosen,
:mod:`sim.sensor_names`) and senses, and every caller (the CLI, the dataset
workers, the tests that need whole captures) goes through it.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass
from functools import lru_cache, partial

import numpy as np

from sim.board_calibration import Calibration, calibrate
from sim.calibration import Unit, misregistration, moved, units
from sim.cell_spec import CellSpec
from sim.defaults import CHECKER_SAMPLES, MISREGISTRATION_FRAMES
from sim.placement.layouts import place_table
from sim.placement.physics import Placer
from sim.randomise import Conditions
from sim.render import Renderer, RenderOutput, RenderScene, SceneObject, create_renderer
from sim.sensor_names import kept_cameras
from sim.sensor_specs import KinectSpec
from sim.sensors.kinect import kinect_depth, pattern_ratio, projector_centre, projector_reach
from sim.sensors.lens import distort, lens_maps
from sim.sensors.response import camera_response, expose
from texrel.camera import Camera, transform_points
from texrel.capture import VIEW_KINDS, Capture, GroundTruth, ObjectPose, View
from texrel.errors import TexrelError
from texrel.workers import run_chains
from texrel.workspace import Workspace, compute_workspace

__all__ = [
    "CellReport",
    "SensorReport",
    "Shot",
    "capture",
    "check_cell",
    "check_lighting",
    "hidden_workspace",
    "photograph",
    "sense",
    "workspace",
]


@dataclass(frozen=True)
class SensorReport:
    """One camera: ``distance`` (m) from the origin, ``down_angle`` (deg) of its
    optical axis below the horizontal, and whether it sees the whole checker."""

    name: str
    kind: str
    position: tuple[float, float, float]
    distance: float
    down_angle: float
    sees_checker: bool | None


@dataclass(frozen=True)
class CellReport:
    """Result of :func:`check_cell`; ``problems`` is empty when the cell is usable.
    ``hidden`` is, per Kinect, the share of the workspace that the cell's
    fixtures hide from it; ``misregistration`` is, per camera, the median and
    95th percentile of the distance (m) over the workspace between where its calibration and
    the first Kinect's put the same point (:func:`sim.calibration.misregistration`,
    the Kinects' depth measured on a capture of the empty cell);
    ``calibration`` is the procedure's result (None: the cell records its
    drawing, or is calibrated exactly)."""

    spec: CellSpec
    sensors: tuple[SensorReport, ...]
    workspace: Workspace
    disc_radius: float
    checker_off_workspace: bool | None
    hidden: dict[str, float]
    misregistration: dict[str, tuple[float, float]]
    problems: tuple[str, ...]
    calibration: Calibration | None = None

    @property
    def usable(self) -> bool:
        """True when nothing stops the cell from being used."""
        return not self.problems


@lru_cache(maxsize=4)
def workspace(spec: CellSpec) -> Workspace:
    """The cell's workspace: seen by every Kinect within its range and in reach."""
    return compute_workspace(
        spec.rgbd_cameras(),
        [head.kinect.z_range for head in spec.heads],
        spec.table_size,
        spec.reach_centre,
        spec.reach_radius,
    )


def _sees_checker(cam: Camera, corners: np.ndarray, normal: np.ndarray) -> bool:
    uv, z = cam.project(corners)
    facing = np.all((cam.centre - corners) @ normal > 0)
    return bool(cam.in_image(uv).all() and np.all(z > 0) and facing)


def _samples(ws: Workspace) -> np.ndarray:
    """(n, 3) the workspace's grid samples on the table top."""
    i, j = np.nonzero(ws.mask)
    return np.column_stack([ws.xs[j], ws.ys[i], np.zeros(len(i))])


def hidden_workspace(spec: CellSpec, ws: Workspace) -> dict[str, float]:
    """Per Kinect colour camera, the share of the workspace's grid samples
    that a fixture of the cell stands between it and."""
    import open3d as o3d

    from sim.render.scene import fixture_mesh

    pts = _samples(ws)
    if not spec.fixtures or not len(pts):
        return {cam.name: 0.0 for cam in spec.rgbd_cameras()}
    solids = o3d.t.geometry.RaycastingScene()
    for fixture in spec.fixtures:
        mesh = fixture_mesh(fixture)
        solids.add_triangles(
            o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
            o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)),
        )
    out = {}
    for cam in spec.rgbd_cameras():
        # rays from the camera reaching each sample at t = 1
        rays = np.hstack([np.broadcast_to(cam.centre, pts.shape), pts - cam.centre])
        hit = solids.test_occlusions(o3d.core.Tensor(rays.astype(np.float32)), 0.0, 1.0).numpy()
        out[cam.name] = float(hit.mean())
    return out


def check_cell(spec: CellSpec) -> CellReport:
    """Check a cell's geometry.

    Parameters
    ----------
    spec : CellSpec

    Returns
    -------
    CellReport
    """
    ws = workspace(spec)
    radius = ws.disc_radius()
    checker = spec.checker.geometry() if spec.checker else None
    sensors = []
    for head in spec.heads:
        for cam, kind in zip(head.cameras(), VIEW_KINDS, strict=True):
            sensors.append(
                SensorReport(
                    name=cam.name,
                    kind=kind,
                    position=tuple(float(v) for v in cam.centre),
                    distance=float(np.linalg.norm(cam.centre)),
                    down_angle=float(np.degrees(np.arcsin(-cam.axis[2]))),
                    sees_checker=(
                        _sees_checker(cam, checker.board_corners(), checker.normal)
                        if checker
                        else None
                    ),
                )
            )
    problems = []
    if radius < spec.min_workspace_radius:
        problems.append(
            f"workspace disc radius {radius:.3f} m is below workspace.min_radius "
            f"{spec.min_workspace_radius:.3f} m"
        )
    off = None
    if checker is None:
        problems.append("no colour checker in the cell: colour calibration is impossible")
    else:
        blind = [s.name for s in sensors if not s.sees_checker]
        if blind:
            problems.append(f"colour checker not fully visible in {', '.join(blind)}")
        hx, hy = checker.board_size[0] / 2, checker.board_size[1] / 2
        gx, gy = np.meshgrid(
            np.linspace(-hx, hx, CHECKER_SAMPLES), np.linspace(-hy, hy, CHECKER_SAMPLES)
        )
        local = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
        board = transform_points(checker.world_from_checker, local)
        off = not ws.contains(board[:, :2]).any()
        if not off:
            problems.append("colour checker overlaps the workspace")
    hidden = hidden_workspace(spec, ws)
    procedure, apart = None, {}
    try:
        if spec.effects.calibration_error and spec.calibration.method == "procedure":
            procedure = calibrate(spec)
        if ws.mask.any():
            apart = misregistration(spec, _samples(ws), depths=_empty_depths(spec))
    except TexrelError as err:
        problems.append(str(err))
    spread = {n: (float(np.nanmedian(d)), float(np.nanpercentile(d, 95))) for n, d in apart.items()}
    problems += [
        f"the cell's fixtures hide {100 * share:.1f} % of the workspace from {name}"
        for name, share in hidden.items()
        if share > 0
    ]
    return CellReport(
        spec, tuple(sensors), ws, radius, off, hidden, spread, tuple(problems), procedure
    )


def _empty_depths(spec: CellSpec) -> dict[str, np.ndarray]:
    """Each Kinect's delivered depth of the empty cell (its first lighting
    preset), the per-pixel median of :data:`~sim.defaults.MISREGISTRATION_FRAMES`
    captures (seeds 0, 1, …): what :func:`check_cell` measures misregistration
    on, the frames' noise averaged so that what stays is the calibration's."""
    preset = next(iter(spec.lighting.values()))
    scene = RenderScene(spec, preset)
    frames = [
        photograph(scene, _raycaster(), seed).capture for seed in range(MISREGISTRATION_FRAMES)
    ]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a pixel never measured: NaN
        return {
            v.name: np.nanmedian([f.view(v.name).depth for f in frames], axis=0)
            for v in frames[0].rgbd_views
        }


def sense(
    scene, renders: dict, visibility, seed: int, built=None, sensors=None
) -> tuple[Capture, GroundTruth]:
    """Turn clean renderings of the cell's cameras into what its sensors deliver.

    Parameters
    ----------
    scene : RenderScene
    renders : dict camera name -> RenderOutput
        For every camera of ``sensors``, rendered with its true geometry
        (:func:`sim.calibration.units`).
    visibility : RaycastRenderer
        Prepared on ``scene``; answers the projectors' line-of-sight queries
        (and gives the IR reflectance and specular weight when a backend's renders
        lack them).
    seed : int
        Seeds every camera's noise (one child seed per camera of the whole
        cell, by its place in the cell, so that a camera's draws do not
        depend on which others are sensed).
    built : dict camera name -> Unit, optional
        The units (default :func:`sim.calibration.units` of the scene's cell).
    sensors : sequence of str or None
        The sensors to sense (:mod:`sim.sensor_names`; None: every one). The
        others' projectors still shine on the Kinects sensed.

    Returns
    -------
    capture : Capture
        Per head, of the sensors sensed: the Kinect's RGBD view (noisy
        depth, corrected by its depth calibration; camera-response colour)
        and the stereo pair's colour views (rectified where their
        calibration rectifies them), each with its calibrated camera and,
        where its images keep lens distortion, the coefficients its
        calibration gives (``dist_coeffs`` in the view's metadata).
    truth : GroundTruth
        The objects' poses in the world (the physical truth; a dataset read
        back gives them as its first RGBD sensor's calibration sees them, the
        frame its poses are scored in) and each camera's instance map, as
        delivered (through the lens).
    """
    built = units(scene.cell) if built is None else built
    first = {name: partial(_given, out) for name, out in renders.items()}
    _, capture, truth = _shoot(scene, first, visibility, seed, built, sensors)
    return capture, truth


def _given(out: RenderOutput) -> RenderOutput:
    return out


def _shoot(scene, first: dict, visibility, seed: int, built, sensors):
    """Render (``first``: camera name -> a callable giving its clean render)
    and sense each camera of ``sensors``, each camera's steps in turn and the
    cameras at once (:func:`texrel.workers.run_chains`); the renders by camera
    name, the capture and the truth (see :func:`sense`)."""
    cell = scene.cell
    keep = set(kept_cameras(cell, sensors))
    cams = cell.cameras()
    rngs = dict(zip((c.name for c in cams), _rngs(seed, len(cams)), strict=True))
    projectors = {
        h.kinect.name: _projector(built[h.kinect.name].true, h.kinect)
        for h in cell.heads
        if h.kinect.active
    }
    names, chains = [], []  # per camera sensed, in the cell's order
    for head in cell.heads:
        kin_name, left, right = (c.name for c in head.cameras())
        if kin_name in keep:
            kinect = _Kinect(scene, visibility, built[kin_name], head.kinect, projectors)
            names.append(kin_name)
            chains.append([first[kin_name], kinect.reach, partial(kinect.sense, rngs[kin_name])])
        sides = ((left, "stereo-left"), (right, "stereo-right")) if left in keep else ()
        for name, kind in sides:
            names.append(name)
            chains.append([first[name], partial(_colour, cell, built[name], kind, rngs[name])])
    shot = dict(zip(names, run_chains(chains), strict=True))  # name -> (render, view, mask)
    checker = cell.checker.geometry() if cell.checker else None
    capture = Capture(tuple(v for _, v, _ in shot.values()), scene.lighting.name, checker)
    masks = {name: mask for name, (_, _, mask) in shot.items()}
    truth = GroundTruth(
        tuple(ObjectPose(o.spec.id, o.world_from_object) for o in scene.objects), masks
    )
    return {name: out for name, (out, _, _) in shot.items()}, capture, truth


@dataclass(frozen=True)
class _Kinect:
    """Sensing one Kinect in two steps (:meth:`reach`, :meth:`sense`): the
    scene, the line-of-sight renderer, its unit, its spec and the active
    projectors by unit name."""

    scene: RenderScene
    visibility: Renderer
    unit: Unit
    kinect: KinectSpec
    projectors: dict

    def reach(self, out: RenderOutput):
        """The render, where the own projector reaches it (H, W) bool and the
        others' brightness over the own there (H, W) float32."""
        kin, name = self.unit.true, self.kinect.name
        projectors = list(self.projectors.values())
        reach = projector_reach(
            kin, out.depth, out.normals, projectors, self.visibility.visible_from
        )
        names = list(self.projectors)
        own = names.index(name) if name in names else None
        lit = reach[own] if own is not None else np.zeros(out.depth.shape, bool)
        centres = np.array([p.centre for p in projectors]).reshape(-1, 3)
        return out, lit, pattern_ratio(kin, out.depth, out.normals, reach, centres, own)

    def sense(self, rng: np.random.Generator, reached):
        """The render, the Kinect's RGBD view and its instance map, as delivered."""
        out, lit, ratio = reached
        cell, unit, name = self.scene.cell, self.unit, self.kinect.name
        models, effects, kin = cell.sensors, cell.effects, unit.true
        surface = out if out.ir is not None else self.visibility.render(self.scene, kin)
        depth = kinect_depth(
            out.depth,
            out.normals,
            surface.ir,
            surface.specular,
            kin,
            self.kinect,
            models,
            effects,
            lit,
            ratio,
            unit.depth,
            rng,
        )
        maps = lens_maps(kin.K, unit.lens, kin.width, kin.height)
        blur = models.vibration_blur if self.kinect.vibration else 0.0
        rgb, exposure = expose(
            out.rgb, camera_response(cell, name), models, effects, rng, blur, maps, kin.K
        )
        meta = exposure.metadata() | _lens_metadata(unit)
        view = View(unit.calibrated, rgb, distort(depth, maps, True), "rgbd", meta)
        return out, view, distort(out.instances, maps, True)


def _colour(cell: CellSpec, unit: Unit, kind: str, rng, out: RenderOutput):
    """The render, a stereo camera's colour view and its instance map, as delivered."""
    cam = unit.true
    maps = lens_maps(cam.K, unit.lens, cam.width, cam.height)
    rgb, exposure = expose(
        out.rgb, camera_response(cell, cam.name), cell.sensors, cell.effects, rng, 0.0, maps, cam.K
    )
    meta = exposure.metadata() | _lens_metadata(unit)
    view = View(unit.calibrated, unit.deliver(rgb), None, kind, meta)
    return out, view, unit.deliver(distort(out.instances, maps, True), True)


def _lens_metadata(unit: Unit) -> dict:
    est = unit.lens_estimate
    return {"dist_coeffs": est.tolist()} if est.any() else {}


def _rngs(seed: int, n: int) -> list[np.random.Generator]:
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n)]


def _projector(camera: Camera, kinect: KinectSpec) -> Camera:
    """The IR projector as a camera: the Kinect's field of view from the projector."""
    T = camera.world_from_camera.copy()
    T[:3, 3] = projector_centre(camera, kinect)
    return Camera(f"{camera.name}_projector", camera.K, camera.width, camera.height, T)


@dataclass(frozen=True, eq=False)
class Shot:
    """One capture with what made it: the placed ``scene``, each camera's
    clean ``renders`` (ideal pinhole images of its true geometry), what the
    sensors delivered (``capture``), its ``truth``, the ``units`` (each
    camera's true and calibrated geometry and lens) and the randomised
    ``conditions`` it was taken under (None: the cell's own)."""

    scene: RenderScene
    renders: dict[str, RenderOutput]
    capture: Capture
    truth: GroundTruth
    units: dict[str, Unit]
    conditions: Conditions | None = None


def check_lighting(cell: CellSpec, names) -> tuple[str, ...]:
    """``names`` as a tuple, each a lighting preset of the cell (else TexrelError)."""
    names = tuple(names)
    unknown = [n for n in names if n not in cell.lighting]
    if not names or unknown:
        raise TexrelError(
            f"unknown lighting {unknown or list(names)}; the cell has {list(cell.lighting)}"
        )
    return names


@lru_cache(maxsize=1)
def _raycaster() -> Renderer:
    return create_renderer("raycast")


def projector_renderer(renderer: Renderer) -> Renderer:
    """The renderer that answers the projectors' line-of-sight queries: the
    raycast backend itself, else one raycast renderer per process (only it
    traces rays from arbitrary points)."""
    return renderer if hasattr(renderer, "visible_from") else _raycaster()


def capture(
    cell: CellSpec,
    objects,
    lighting: str,
    renderer: Renderer,
    rng: np.random.Generator,
    placer: Placer | None = None,
    at=None,
    layout: str = "separated",
    conditions: Conditions | None = None,
    sensors=None,
) -> Shot:
    """Place objects on the cell's table, render the cameras and sense.

    Parameters
    ----------
    cell : CellSpec
    objects : sequence of ObjectSpec
        The objects to drop on the table (may be empty).
    lighting : str
        A lighting preset of the cell.
    renderer : Renderer
        From :func:`sim.render.create_renderer`.
    rng : numpy.random.Generator
        Drives the placement, then seeds the sensors' noise.
    placer : Placer, optional
        A physics session to reuse (one is opened and closed otherwise).
    at : sequence of (x, y, yaw) or None, optional
        Given spots (see :func:`sim.placement.layouts.place_table`).
    layout : str
        How the objects lie, one of :data:`sim.placement.layouts.LAYOUTS`.
    conditions : Conditions or None
        Randomised conditions (:func:`sim.randomise.draw_conditions`) to take
        it under: the objects are placed on the cell's own workspace, then
        lit, coloured and seen as ``conditions`` make the cell and preset.
    sensors : sequence of str or None
        The sensors to render and sense, by name (:mod:`sim.sensor_names`;
        None: every one); each camera's images are the same as with all.

    Returns
    -------
    Shot
    """
    (preset,) = check_lighting(cell, [lighting])
    kept_cameras(cell, sensors)  # a bad choice fails before any work
    if placer is None:
        with Placer() as own:
            return capture(
                cell, objects, lighting, renderer, rng, own, at, layout, conditions, sensors
            )
    objects = tuple(objects)
    poses, _ = place_table(
        placer, objects, workspace(cell), rng, at=at, layout=layout, cameras=cell.rgbd_cameras()
    )
    placed = tuple(SceneObject(s, p) for s, p in zip(objects, poses, strict=True))
    seen, light, built = cell, cell.lighting[preset], units(cell)
    if conditions is not None:
        seen, light = conditions.apply(cell, light)
        built = moved(built, seen)
    seed = int(rng.integers(2**32))
    shot = photograph(RenderScene(seen, light, placed), renderer, seed, built, sensors)
    return shot if conditions is None else dataclasses.replace(shot, conditions=conditions)


def photograph(scene: RenderScene, renderer: Renderer, seed: int, built=None, sensors=None) -> Shot:
    """Render the cameras of the scene's cell with their true geometry and
    sense, the sensors' noise seeded by ``seed`` (``built``: the units,
    default :func:`sim.calibration.units` of the scene's cell; ``sensors``:
    the sensors to render and sense, None for every one). The cameras are
    rendered and sensed at once on the process's task threads
    (:func:`texrel.workers.task_threads`; rendered in turn first where the
    backend is not ``concurrent``), with the same result on any number."""
    built = units(scene.cell) if built is None else built
    keep = kept_cameras(scene.cell, sensors)
    renderer.prepare(scene)
    if renderer.concurrent:  # each camera rendered in its own chain
        first = {name: partial(renderer.render, scene, built[name].true) for name in keep}
    else:
        first = {name: partial(_given, renderer.render(scene, built[name].true)) for name in keep}
    visibility = projector_renderer(renderer)
    visibility.prepare(scene)
    renders, sensed, truth = _shoot(scene, first, visibility, seed, built, sensors)
    return Shot(scene, renders, sensed, truth, built)
