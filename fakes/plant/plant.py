"""The simulated cell: step the physics, move the flange, read the wrist sensor and the truth."""

from __future__ import annotations

import mujoco
import numpy as np

from fakes.plant.model import PlantConfig, build_mjcf, geom_name
from fakes.plant.obstacles import Obstacle, Part
from fakes.plant.truth import GroundTruth, RawContact, classify
from fakes.scene import Points, SceneSnapshot

NO_CONTACT = GroundTruth(frozenset())
END_CAP_FACTOR = 1.5
"""A contact within this many DLO radii (half-widths for a strip) of the tip is at the free end."""


class Plant:
    """One cell in MuJoCo, deterministic: the same commands give the same run.

    The wrist wrench is the load the tool puts on the sensor, in the sensor frame S (origin at
    the flange face, axes those of the world frame turned with the tool by the yaw and the tilt;
    without those joints S never turns): at rest it is the tool's and the DLO's weight
    pulling down, F_z = -(m_tool + m_dlo) g.
    """

    def __init__(self, config: PlantConfig | None = None) -> None:
        self.config = config or PlantConfig()
        self.model = mujoco.MjModel.from_xml_string(build_mjcf(self.config))
        self.data = mujoco.MjData(self.model)
        self._start = np.array(self.config.flange_start_w_m, dtype=float)
        self._flex = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_FLEX, "dlo")
        self._force = self.model.sensor("force").adr[0]
        self._torque = self.model.sensor("torque").adr[0]
        self._flange = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "flange")
        self._site = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, "ft")
        self._yaw = self.model.joint("yaw").qposadr[0] if self.config.yaw_joint else None
        self._tilt = self.model.joint("tilt").qposadr[0] if self.config.tilt_joint else None
        self._tilt_ctrl = self.model.actuator("servo_tilt").id if self.config.tilt_joint else None
        self._contact_force = np.zeros(6)
        self._parts = self._geom_parts()
        material = self.config.material
        self._end_cap_m = END_CAP_FACTOR * max(material.outer_radius_m, material.half_width_m)
        mujoco.mj_forward(self.model, self.data)

    @property
    def time_s(self) -> float:
        """Simulated time since start."""
        return float(self.data.time)

    @property
    def solver_warnings(self) -> int:
        """How often MuJoCo warned of an ill-conditioned solve so far (see fakes/README.md)."""
        warnings = (mujoco.mjtWarning.mjWARN_INERTIA, mujoco.mjtWarning.mjWARN_BADQACC)
        return sum(int(self.data.warning[w].number) for w in warnings)

    def command_flange(
        self, target_w_m: Points, yaw_rad: float | None = None, tilt_rad: float | None = None
    ) -> None:
        """Set the servo targets: the flange goes there with the servos' lag; ``yaw_rad``, if
        given, turns the tool to that angle about the vertical (counter-clockwise seen from
        above, 0 at the start); ``tilt_rad`` tilts it about ``PlantConfig.tilt_axis``.

        :raises ValueError: for a yaw (a tilt) when the plant has no yaw (tilt) joint.
        """
        self.data.ctrl[:3] = np.asarray(target_w_m, dtype=float) - self._start
        if yaw_rad is not None:
            if self._yaw is None:
                raise ValueError("this plant has no yaw joint (PlantConfig.yaw_joint)")
            self.data.ctrl[3] = yaw_rad
        if tilt_rad is not None:
            if self._tilt_ctrl is None:
                raise ValueError("this plant has no tilt joint (PlantConfig.tilt_joint)")
            self.data.ctrl[self._tilt_ctrl] = tilt_rad

    def step(self, steps: int = 1) -> None:
        """Advance the physics by ``steps`` time steps."""
        mujoco.mj_step(self.model, self.data, nstep=steps)

    def advance(self, duration_s: float) -> None:
        """Advance the physics by (a whole number of steps closest to) ``duration_s``."""
        self.step(max(1, round(duration_s / self.model.opt.timestep)))

    def state(self) -> Points:
        """Everything that determines the future: time, positions, velocities, targets."""
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        state: Points = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, state, spec)
        return state

    def restore(self, state: Points) -> None:
        """Go back to a ``state()`` of this plant or of one that differs only in obstacles."""
        mujoco.mj_setState(self.model, self.data, state, mujoco.mjtState.mjSTATE_INTEGRATION)
        mujoco.mj_forward(self.model, self.data)

    def wrench_sensor(self) -> Points:
        """Fx, Fy, Fz (N), Tx, Ty, Tz (N·m) that the tool puts on the wrist sensor, frame S.

        MuJoCo's force and torque sensors leave out contact forces on a flex (its
        ``mj_rnePostConstraint`` adds contact forces through the bodies of the contact's geoms,
        and a flex contact has none on the flex side), so the loads of the obstacles on the
        DLO are added here: every contact force acting on the DLO, and its moment about the
        sensor. (Weight and inertia of the DLO are in the sensors already: its vertices are
        bodies inside the tool.) MuJoCo's sensors report in the site's frame, which turns with
        the tool; the contact forces, found in the world frame, are turned into it (at yaw 0
        the site's frame is the world's exactly, and so is the sum).
        """
        wrench: Points = -np.concatenate(
            [
                self.data.sensordata[self._force : self._force + 3],
                self.data.sensordata[self._torque : self._torque + 3],
            ]
        )
        origin = self.data.site_xpos[self._site]
        to_site = self.data.site_xmat[self._site].reshape(3, 3).T  # world -> S
        for j in range(self.data.ncon):
            on_dlo = self._force_on_dlo(j)
            if on_dlo is not None:
                (fx, fy, fz) = to_site @ on_dlo
                (rx, ry, rz) = to_site @ (self.data.contact[j].pos - origin)
                wrench += (fx, fy, fz, ry * fz - rz * fy, rz * fx - rx * fz, rx * fy - ry * fx)
        return wrench

    def _force_on_dlo(self, j: int) -> Points | None:
        """The force (world) the contact ``j`` exerts on the DLO, None if not the DLO's."""
        contact = self.data.contact[j]
        if self._flex not in (contact.flex[0], contact.flex[1]):
            return None
        mujoco.mj_contactForce(self.model, self.data, j, self._contact_force)
        in_world: Points = contact.frame.reshape(3, 3).T @ self._contact_force[:3]
        return in_world if contact.flex[1] == self._flex else -in_world  # on the second side

    def flange_target_w_m(self) -> Points:
        """Where the servos are told to hold the flange (it sags a little under load)."""
        target: Points = self._start + self.data.ctrl[:3]
        return target

    def flange_w_m(self) -> Points:
        """Where the flange (and the sensor) is."""
        position: Points = self.data.xpos[self._flange].copy()
        return position

    def yaw_target_rad(self) -> float:
        """The angle the yaw servo is told to hold (0 without a yaw joint)."""
        return float(self.data.ctrl[3]) if self._yaw is not None else 0.0

    def yaw_rad(self) -> float:
        """The tool's turn about the vertical, counter-clockwise seen from above (0 without a
        yaw joint)."""
        return float(self.data.qpos[self._yaw]) if self._yaw is not None else 0.0

    def tilt_target_rad(self) -> float:
        """The angle the tilt servo is told to hold (0 without a tilt joint)."""
        return float(self.data.ctrl[self._tilt_ctrl]) if self._tilt_ctrl is not None else 0.0

    def tilt_rad(self) -> float:
        """The tool's tilt about ``PlantConfig.tilt_axis`` (0 without a tilt joint)."""
        return float(self.data.qpos[self._tilt]) if self._tilt is not None else 0.0

    def dlo_points_w_m(self) -> Points:
        """The DLO's centre line, from the clamp to the free end."""
        start = self.model.flex_vertadr[self._flex]
        count = self.model.flex_vertnum[self._flex]
        points: Points = self.data.flexvert_xpos[start : start + count].copy()
        return points

    def raw_contacts(self) -> list[RawContact]:
        """MuJoCo's contacts between the DLO and obstacle parts."""
        found = []
        for j in range(self.data.ncon):
            contact = self.data.contact[j]
            side = (
                0 if contact.flex[0] == self._flex else 1 if contact.flex[1] == self._flex else -1
            )
            if side < 0:
                continue
            geom = int(contact.geom[1 - side])
            if geom in self._parts:
                obstacle, part = self._parts[geom]
                found.append(
                    RawContact(
                        part,
                        obstacle,
                        contact.pos.copy(),
                        int(contact.elem[side]),
                        -float(contact.dist),
                    )
                )
        return found

    def ground_truth(self) -> GroundTruth:
        """The classified contacts now."""
        if self.data.ncon == 0:
            return NO_CONTACT
        points = self.dlo_points_w_m()
        return classify(self.raw_contacts(), points[-1], self._end_cap_m, len(points) - 2)

    def scene(self) -> SceneSnapshot:
        """The geometry the fake camera draws."""
        material = self.config.material
        return SceneSnapshot(
            time_s=self.time_s,
            dlo_centreline_w_m=self.dlo_points_w_m(),
            dlo_radius_m=max(material.outer_radius_m, material.half_width_m),
            parts=tuple(part.as_scene() for _, part in self._parts.values()),
            flange_w_m=self.flange_w_m(),
        )

    def _geom_parts(self) -> dict[int, tuple[Obstacle, Part]]:
        parts = {}
        for obstacle in self.config.obstacles:
            for part in obstacle.parts:
                geom = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, geom_name(part))
                parts[geom] = (obstacle, part)
        return parts
