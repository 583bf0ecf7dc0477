"""The cell file: TOML read into the cell's frozen specs, strictly validated.

:func:`load_cell` builds a :class:`~sim.cell_spec.CellSpec`, with the
heads of :mod:`sim.sensor_specs`, from a cell file. Every problem in a file
raises one :class:`~texrel.errors.ConfigError` naming the file, the key path
and the bad value.
"""

from __future__ import annotations

import math

import numpy as np

from sim.cell_spec import (
    COLOUR_MODELS,
    FIXTURE_KINDS,
    WHITE_BALANCE,
    CellSpec,
    CheckerSpec,
    ColourSpec,
    FixtureSpec,
    LightingSpec,
    LightSpec,
)
from sim.defaults import BLACKBODY_RANGE, COLOUR_CAMERA
from sim.randomise import read_randomise
from sim.schema import NAME, Section, ir_reflectance, read_toml
from sim.schema import spectrum_name as _spectrum
from sim.sensor_specs import (
    CALIBRATION_METHODS,
    EFFECTS,
    BoardSpec,
    CalibrationSpec,
    EffectsSpec,
    HeadSpec,
    Intrinsics,
    KinectSpec,
    SensorSpec,
    StereoSpec,
)
from sim.spectra import camera_sensitivities, illuminant, reflectance
from sim.textures import TABLE_PATTERNS, Finish, TableTexture, Wear
from texrel.errors import ConfigError

__all__ = ["load_cell"]


def _camera(sec: Section, default: str) -> str:
    return _spectrum(sec, "camera", camera_sensitivities, default)


def _light_spectrum(sec: Section) -> str:
    """``spectrum``, or ``temperature`` (K) as shorthand for a blackbody."""
    if sec.has("temperature") == sec.has("spectrum"):
        raise sec.error("spectrum", "give either spectrum or temperature (K)")
    if sec.has("temperature"):
        return f"blackbody:{sec.number('temperature', *BLACKBODY_RANGE):g}"
    return _spectrum(sec, "spectrum", illuminant)


def _read_intrinsics(sec: Section) -> Intrinsics:
    width = sec.integer("width", 16, 8192)
    height = sec.integer("height", 16, 8192)
    return Intrinsics(
        fx=sec.number("fx", 0, lo_open=True),
        fy=sec.number("fy", 0, lo_open=True),
        cx=sec.number("cx", 0, width),
        cy=sec.number("cy", 0, height),
        width=width,
        height=height,
    )


def _read_colour(sec: Section) -> ColourSpec:
    spec = ColourSpec(
        model=sec.string("model", COLOUR_MODELS),
        white_balance=sec.string("white_balance", WHITE_BALANCE),
        white_balance_light=_spectrum(sec, "white_balance_light", illuminant),
    )
    sec.done()
    return spec


def _read_kinect(sec: Section, camera: str) -> KinectSpec:
    z_range = sec.vector("z_range", 2, 0.05, 20.0)
    if z_range[0] >= z_range[1]:
        raise sec.error("z_range", f"near must be below far, got {list(z_range)}")
    spec = KinectSpec(
        name=sec.name("name"),
        intrinsics=_read_intrinsics(sec),
        z_range=z_range,
        ir_offset=sec.number("ir_offset", -0.5, 0.5),
        projector_baseline=sec.number("projector_baseline", 0, 0.5, lo_open=True),
        active=sec.boolean("active"),
        vibration=sec.boolean("vibration"),
        camera=_camera(sec, camera),
    )
    sec.done()
    return spec


def _read_stereo(sec: Section, camera: str) -> StereoSpec:
    spec = StereoSpec(
        name=sec.name("name"),
        intrinsics=_read_intrinsics(sec),
        baseline=sec.number("baseline", 0, 1.0, lo_open=True),
        offset=sec.vector("offset", 3, -0.5, 0.5),
        camera=_camera(sec, camera),
    )
    sec.done()
    return spec


def _read_head(sec: Section, table_size) -> HeadSpec:
    camera = _camera(sec, COLOUR_CAMERA)
    head = HeadSpec(
        name=sec.name("name"),
        position=sec.vector("position", 3, -10.0, 10.0),
        target=sec.vector("look_at", 3, -10.0, 10.0),
        kinect=_read_kinect(sec.section("kinect"), camera),
        stereo=_read_stereo(sec.section("stereo"), camera),
    )
    sec.done()
    if head.position[2] <= 0:
        raise sec.error("position", f"must be above the table (z > 0), got {list(head.position)}")
    if np.allclose(head.position, head.target):
        raise sec.error("look_at", f"coincides with the position {list(head.position)}")
    for cam in head.cameras():
        c, d = cam.centre, cam.axis
        hit = c - d * (c[2] / d[2]) if d[2] < 0 else None
        if hit is None or abs(hit[0]) > table_size[0] / 2 or abs(hit[1]) > table_size[1] / 2:
            raise sec.error(
                "look_at",
                f"camera {cam.name!r} does not look at the table (axis {np.round(d, 3).tolist()}"
                f" from {np.round(c, 3).tolist()}), got {list(head.target)}",
            )
    return head


def _read_light(sec: Section) -> LightSpec:
    kind = sec.string("kind", ("point", "area"))
    light = LightSpec(
        kind=kind,
        position=sec.vector("position", 3, -20.0, 20.0),
        intensity=sec.number("intensity", 0.0),
        spectrum=_light_spectrum(sec),
        size=sec.number("size", 0, 10.0, lo_open=True) if kind == "area" else 0.0,
    )
    sec.done()
    if light.position[2] <= 0:
        raise sec.error("position", f"must be above the table (z > 0), got {list(light.position)}")
    return light


def _read_lighting(sec: Section, name: str) -> LightingSpec:
    ambient = sec.section("ambient")
    spec = LightingSpec(
        name=name,
        ambient_intensity=ambient.number("intensity", 0.0),
        ambient_spectrum=_light_spectrum(ambient),
        lights=tuple(_read_light(s) for s in sec.sections("lights")),
    )
    ambient.done()
    sec.done()
    return spec


def _read_sensors(sec: Section) -> SensorSpec:
    spec = SensorSpec(
        seed=sec.integer("seed", 0),
        interference_loss=sec.number("interference_loss", 0.0, 1.0),
        interference_corrupt=sec.number("interference_corrupt", 0.0, 1.0),
        mixing=sec.number("mixing", 0.0, 0.5),
        white_balance_error=sec.number("white_balance_error", 0.0, 0.5),
        full_well=sec.number("full_well", 0, lo_open=True),
        read_noise=sec.number("read_noise", 0.0),
        exposure_target=sec.number("exposure_target", 0, 1.0, lo_open=True),
        photon_rate=sec.number("photon_rate", 0, lo_open=True),
        max_exposure=sec.number("max_exposure", 0, 10.0, lo_open=True),
        lens_k1=sec.number("lens_k1", -1.0, 1.0),
        lens_k2=sec.number("lens_k2", -2.0, 2.0),
        lens_tangential=sec.number("lens_tangential", 0.0, 0.05),
        lens_spread=sec.number("lens_spread", 0.0, 1.0),
        vibration_blur=sec.number("vibration_blur", 0.0, 20.0),
        optical_blur=sec.number("optical_blur", 0.0, 10.0),
    )
    if spec.interference_loss + spec.interference_corrupt > 1:
        raise sec.error("interference_corrupt", "loss and corrupt probabilities exceed 1 together")
    sec.done()
    return spec


def _read_effects(sec: Section) -> EffectsSpec:
    spec = EffectsSpec(**{n: sec.boolean(n) for n in EFFECTS})
    sec.done()
    return spec


def _read_board(sec: Section, lighting) -> BoardSpec:
    squares = tuple(int(v) for v in sec.vector("squares", 2, 3, 40))
    if any(v != int(v) for v in sec.get("squares")) or sum(squares) % 2 == 0:
        raise sec.error("squares", f"must be whole counts, one even and one odd, got {squares}")
    poses = sec.vector_list("poses", 5)
    if not poses:
        raise sec.error("poses", "needs at least one board pose (the common one)")
    thickness = sec.number("thickness_mm", 0, 50.0, lo_open=True) / 1000.0
    for i, (_, _, z, tilt, _) in enumerate(poses):
        if not (0.0 <= z <= 2.0 and 0.0 <= tilt <= 80.0):
            raise sec.error(f"poses[{i}]", "height must lie in [0, 2] m and tilt in [0, 80] deg")
        if tilt == 0.0 and abs(z - thickness) > 1e-6:
            raise sec.error(f"poses[{i}]", f"a flat pose lies on the table: z = {thickness} m")
    if not any(p[3] == 0.0 for p in poses):
        raise sec.error("poses", "needs a pose flat on the table (tilt 0) to register the units")
    spec = BoardSpec(
        squares=squares,
        square=sec.number("square_mm", 0, 500.0, lo_open=True) / 1000.0,
        thickness=thickness,
        lighting=sec.string("lighting", choices=tuple(lighting)),
        poses=tuple(tuple(p) for p in poses),
    )
    sx, sy = spec.size
    outline = np.array(
        [[u, v, -spec.thickness] for u in (-sx / 2, sx / 2) for v in (-sy / 2, sy / 2)]
    )
    for k in range(len(poses)):
        T = spec.world_from_board(k)
        if (outline @ T[:3, :3].T + T[:3, 3])[:, 2].min() < -1e-9:
            raise sec.error(f"poses[{k}]", f"the board would cut the table in pose {poses[k]}")
    sec.done()
    return spec


def _read_calibration(sec: Section, lighting) -> CalibrationSpec:
    method = sec.string("method", CALIBRATION_METHODS)
    board = _read_board(sec.section("board"), lighting) if sec.has("board") else None
    if method == "procedure" and board is None:
        raise sec.error("board", "the procedure method needs a [calibration.board] recipe")
    spec = CalibrationSpec(
        method=method,
        seed=sec.integer("seed", 0),
        position=sec.number("position_mm", 0.0, 100.0) / 1000.0,
        rotation=math.radians(sec.number("rotation_deg", 0.0, 10.0)),
        focal=sec.number("focal_px", 0.0, 100.0),
        centre=sec.number("centre_px", 0.0, 100.0),
        depth_scale=sec.number("depth_scale", 0.0, 0.1),
        depth_offset=sec.number("depth_offset_mm", 0.0, 100.0) / 1000.0,
        disparity_field=sec.number("disparity_field_px", 0.0, 5.0),
        board=board,
    )
    sec.done()
    return spec


def _read_checker(sec: Section) -> CheckerSpec:
    spec = CheckerSpec(
        position=sec.vector("position", 2, -10.0, 10.0),
        yaw_deg=sec.number("yaw_deg", -360.0, 360.0),
        scale=sec.number("scale", 0, 10.0, lo_open=True),
        thickness=sec.number("thickness", 0, 0.05, lo_open=True),
    )
    sec.done()
    return spec


def _read_finish(table: Section) -> Finish | None:
    """The table's optional ``texture`` and ``wear`` tables (None when neither is given)."""
    texture = wear = None
    if table.has("texture"):
        sec = table.section("texture")
        texture = TableTexture(
            pattern=sec.string("pattern", TABLE_PATTERNS),
            scale=sec.number("scale_mm", 0.1, 1000.0),
            contrast=sec.number("contrast", 0.0, 0.5),
            seed=sec.integer("seed", 0, 2**32 - 1, default=0),
        )
        sec.done()
    if table.has("wear"):
        sec = table.section("wear")
        wear = Wear(
            amount=sec.number("amount", 0.0, 1.0),
            contrast=sec.number("contrast", -0.5, 0.5),
            scale=sec.number("scale_mm", 1.0, 1000.0),
            seed=sec.integer("seed", 0, 2**32 - 1, default=0),
        )
        sec.done()
    return None if texture is None and wear is None else Finish(texture, wear)


def _read_fixture(sec: Section) -> FixtureSpec:
    name, kind = sec.string("name"), sec.string("kind", FIXTURE_KINDS)
    if kind == "box":
        a, b = sec.vector("centre", 3, -10.0, 10.0), sec.vector("size", 3, 0.001, 10.0)
        shape = {"yaw_deg": sec.number("yaw_deg", -360.0, 360.0, default=0.0)}
    else:
        a, b = sec.vector("start", 3, -10.0, 10.0), sec.vector("end", 3, -10.0, 10.0)
        shape = {"radius": sec.number("radius", 0.0, 1.0, lo_open=True)}
        if math.dist(a, b) < 1e-3:
            raise sec.error("end", f"{list(b)} is where the cylinder starts")
    shape["ir"] = ir_reflectance(sec, "painted")
    spec = FixtureSpec(name, kind, sec.colour("colour"), a, b, **shape)
    sec.done()
    return spec


def _check_unique_names(path, heads: tuple[HeadSpec, ...]) -> None:
    """Head names are unique among heads; camera names among all cameras."""
    seen: dict[tuple[str, str], str] = {}
    for i, head in enumerate(heads):
        entries = [("head", "name", head.name), ("camera", "kinect.name", head.kinect.name)]
        entries += [("camera", "stereo.name", cam.name) for cam in head.cameras()[1:]]
        for space, key, name in entries:
            if (space, name) in seen:
                raise ConfigError(
                    path,
                    f"heads[{i}].{key}",
                    f"duplicate {space} name {name!r} (as {seen[space, name]})",
                )
            seen[space, name] = f"heads[{i}].{key}"


def load_cell(path) -> CellSpec:
    """Load and validate a cell TOML file.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    CellSpec

    Raises
    ------
    ConfigError
        On the first problem, naming the file, key path and bad value.
    """
    root = Section(read_toml(path), path)
    cell = root.section("cell")
    table = root.section("table")
    robot = root.section("robot")
    workspace = root.section("workspace")
    table_size = table.vector("size", 2, 0.1, 20.0)
    heads = tuple(_read_head(s, table_size) for s in root.sections("heads"))
    _check_unique_names(path, heads)
    lighting_sec = root.section("lighting")
    if not lighting_sec.data:
        raise lighting_sec.error("", "needs at least one lighting preset")
    lighting = {}
    for name in list(lighting_sec.data):
        if not NAME.match(name):
            raise lighting_sec.error(name, "preset names must be identifiers")
        lighting[name] = _read_lighting(lighting_sec.section(name), name)
    spec = CellSpec(
        name=cell.name("name"),
        file=str(path),
        table_size=table_size,
        table_colour=table.colour("colour"),
        table_ir=ir_reflectance(table, "laminate"),
        table_spectrum=(
            _spectrum(table, "spectrum", reflectance) if table.has("spectrum") else None
        ),
        table_finish=_read_finish(table),
        reach_centre=robot.vector("base", 2, -10.0, 10.0),
        reach_radius=robot.number("reach", 0, 10.0, lo_open=True),
        min_workspace_radius=workspace.number("min_radius", 0, 5.0, lo_open=True),
        heads=heads,
        checker=_read_checker(root.section("checker")) if root.has("checker") else None,
        fixtures=tuple(_read_fixture(s) for s in root.sections("fixtures", [], min_len=0)),
        lighting=lighting,
        colour=_read_colour(root.section("colour")),
        sensors=_read_sensors(root.section("sensors")),
        calibration=_read_calibration(root.section("calibration"), lighting),
        effects=_read_effects(root.section("effects")),
        randomise=read_randomise(root.section("randomise", {}), lighting),
    )
    for sec in (cell, table, robot, workspace, lighting_sec, root):
        sec.done()
    return spec
