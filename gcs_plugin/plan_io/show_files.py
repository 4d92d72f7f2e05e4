"""Writing a show-scale plan (`mission.show_pipeline`): thousands of plan directories' files fast.

Every member of a family (`mission.show_plan.Family`) has the representative's items with moved
positions and the representative's trajectory moved by its offset. So each file is rendered once
per family as a text template (`mission.files.plan_to_text`, `wpl_to_text`,
`plan_io.trajectory_files.write_trajectory_csv` on the representative) whose varying numbers
(home, the positional items' latitude / longitude / altitude, the trajectory's x, y, z) become
format fields; a member's file is the template filled with its own numbers, formatted exactly
as those functions format them (`repr` of the float), so the .plan and .waypoints bytes are the
same as theirs (tested). The trajectory files' t_s, light and colour are too; their x, y, z are
written to the micrometre with numpy digit arithmetic (`fixed_width_rows`: the ~1,600 shortest
float reprs per vehicle were most of the time), and the summary's verified minimum separation is
lowered by twice the rounding bound so that it holds for the files as written.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from gcs_plugin.plan_io.trajectory_files import COLUMNS, trajectory_path
from mission.files import plan_to_text, wpl_to_text
from mission.model import MissionItem, Trajectory, VehicleMission
from mission.networks import MavlinkAddress
from mission.show_plan import ShowPlan

_HOME_RE = re.compile(r'("plannedHomePosition": \[\s*)([^,\s]+)(,\s*)([^,\s]+)(,\s*)([^\s\]]+)')
_MAVLINK_RE = re.compile(r'("mavlink": \{\{\s*"network": )(\d+)(,\s*"systemId": )(\d+)')
_TAIL_RE = re.compile(r"(, )([^,\[\]]+)(, )([^,\[\]]+)(, )([^,\[\]]+)(\]\}[,]?)$")
_POSITIONAL = (16, 21, 22)
CHUNK_MEMBERS = 256


def _esc(s: str) -> str:
    return s.replace("{", "{{").replace("}", "}}")


def _positional(items: Sequence[MissionItem]) -> list[int]:
    return [i for i, it in enumerate(items) if it.command in _POSITIONAL]


def plan_template(vm: VehicleMission, fences: tuple, mavlink: tuple[int, int] | None = None
                  ) -> str:
    """The representative's .plan text with home and positional coordinates as fields (and,
    with `mavlink`, the address as the named fields `net`, `sid`)."""
    text = plan_to_text(vm.items, vm.home, vm.cruise_speed_m_s, vm.cruise_speed_m_s, fences,
                        mavlink=mavlink)
    lines = text.split("\n")
    item_lines = [k for k, line in enumerate(lines) if '"type": "SimpleItem"' in line]
    pos = set(_positional(vm.items))
    out = [_esc(line) for line in lines]
    f = 3
    for n, k in enumerate(item_lines):
        if n in pos:
            m = _TAIL_RE.search(lines[k])
            if m is None:
                raise ValueError(f"unexpected .plan item line {lines[k]!r}")
            head = _esc(lines[k][:m.start()])
            out[k] = f"{head}, {{{f}}}, {{{f + 1}}}, {{{f + 2}}}{_esc(m.group(7))}"
            f += 3
    joined = "\n".join(out)
    joined, count = _HOME_RE.subn(lambda m: f"{m.group(1)}{{0}}{m.group(3)}{{1}}{m.group(5)}{{2}}",
                                  joined)
    if count != 1:
        raise ValueError("no plannedHomePosition in the .plan text")
    if mavlink is not None:
        joined, count = _MAVLINK_RE.subn(lambda m: f"{m.group(1)}{{net}}{m.group(3)}{{sid}}",
                                         joined)
        if count != 1:
            raise ValueError("no mavlink address in the .plan text")
    return joined


def wpl_template(vm: VehicleMission) -> str:
    lines = wpl_to_text(vm.items, vm.home).split("\n")
    pos = set(_positional(vm.items))
    out = [_esc(line) for line in lines]
    home = lines[1].split("\t")
    out[1] = "\t".join([*home[:8], "{0}", "{1}", "{2}", home[11]])
    f = 3
    for n in range(len(vm.items)):
        if n in pos:
            cols = lines[n + 2].split("\t")
            out[n + 2] = "\t".join([*cols[:8], f"{{{f}}}", f"{{{f + 1}}}", f"{{{f + 2}}}",
                                    cols[11]])
            f += 3
    return "\n".join(out)


def _values(vm: VehicleMission, positional: list[int]) -> list[str]:
    """The member's numbers as both writers format them (repr of the float)."""
    h = vm.home
    vals = [repr(float(h.lat_deg)), repr(float(h.lon_deg)), repr(float(h.alt_amsl_m))]
    for i in positional:
        it = vm.items[i]
        vals += [repr(it.x / 1e7), repr(it.y / 1e7), repr(float(it.z))]
    return vals


#: x, y, z of the trajectory files of a show are written to the micrometre (fixed width).
POSITION_DECIMALS = 6
ROUNDING_BOUND_M = 0.5e-6 * 3 ** 0.5


def fixed_width_rows(values: np.ndarray, decimals: int = POSITION_DECIMALS) -> list[str]:
    """(R, C) numbers → R strings "v,v,v" with `decimals` decimals, each field of one fixed
    width (sign or 0, zero-padded integer part, point, decimals: Python's float() reads it),
    formatted by numpy digit arithmetic instead of one Python call per number."""
    scale = 10 ** decimals
    q = np.rint(np.asarray(values, dtype=float) * scale).astype(np.int64)
    neg, a = q < 0, np.abs(q)
    int_digits = max(1, len(str(int(a.max()) // scale))) if a.size else 1
    width = 1 + int_digits + 1 + decimals
    r, c = q.shape
    out = np.empty((r, c, width + 1), dtype=np.uint8)
    out[:, :, 0] = np.where(neg, ord("-"), ord("0"))
    digits = a
    for pos in range(width - 1, 0, -1):
        if pos == 1 + int_digits:
            out[:, :, pos] = ord(".")
            continue
        out[:, :, pos] = ord("0") + digits % 10
        digits = digits // 10
    out[:, :, width] = ord(",")
    flat = out.reshape(r, c * (width + 1))[:, :-1].tobytes().decode("ascii")
    w = c * (width + 1) - 1
    return [flat[i * w:(i + 1) * w] for i in range(r)]


class TrajectoryTemplate:
    """The trajectory file of any translate of one trajectory: t_s, light and colour as
    `write_trajectory_csv` writes them, x, y, z fixed to the micrometre (`fixed_width_rows`;
    the verified minimum separation is reported less twice `ROUNDING_BOUND_M`)."""

    def __init__(self, traj: Trajectory) -> None:
        self.pre = [f"{float(t)!r}," for t in traj.t_s.tolist()]
        self.suf = [f",{int(on)},{round(r)},{round(g)},{round(b)}\r\n" for on, (r, g, b) in
                    zip(traj.light_on.tolist(), traj.color_rgb.tolist(), strict=True)]
        self.head = ",".join(COLUMNS) + "\r\n"

    def texts(self, positions_enu_m: np.ndarray) -> list[str]:
        """Files for (k, R, 3) positions (k translates), one numpy formatting pass."""
        k, r, _ = positions_enu_m.shape
        rows = fixed_width_rows(positions_enu_m.reshape(k * r, 3))
        return [self.head + "".join([a + xyz + b for a, xyz, b in zip(
            self.pre, rows[j * r:(j + 1) * r], self.suf, strict=True)]) for j in range(k)]


def write_show_files(tmp: Path, plan: ShowPlan, missions: Sequence[VehicleMission],
                     fences: tuple, progress: Callable[[str, int, int], None] | None = None,
                     addresses: Mapping[int, MavlinkAddress] | None = None) -> None:
    """Every vehicle's .plan, .waypoints and trajectory CSV of `plan` into `tmp`; `addresses`
    (vehicle id → `mission.networks.MavlinkAddress`) goes into each .plan."""
    done, total = 0, len(missions)
    for f in plan.families:
        rep = missions[int(f.members[0])]
        positional = _positional(rep.items)
        rep_address = addresses[rep.vehicle_id] if addresses else None
        plan_tpl = plan_template(rep, fences, (rep_address.network, rep_address.system_id)
                                 if rep_address else None)
        wpl_tpl = wpl_template(rep)
        traj_tpl = TrajectoryTemplate(rep.trajectory)
        members = f.members.tolist()
        for c0 in range(0, len(members), CHUNK_MEMBERS):
            chunk = members[c0:c0 + CHUNK_MEMBERS]
            csvs = traj_tpl.texts(np.stack([missions[v].trajectory.pos_enu_m for v in chunk]))
            for v, csv_text in zip(chunk, csvs, strict=True):
                vm = missions[v]
                vals = _values(vm, positional)
                a = addresses[vm.vehicle_id] if addresses else None
                named = {"net": a.network, "sid": a.system_id} if a else {}
                (tmp / f"vehicle_{vm.vehicle_id}.plan").write_text(plan_tpl.format(*vals,
                                                                                  **named))
                (tmp / f"vehicle_{vm.vehicle_id}.waypoints").write_text(wpl_tpl.format(*vals))
                trajectory_path(tmp, vm.vehicle_id).write_text(csv_text, newline="")
                done += 1
                if progress is not None and (done % 200 == 0 or done == total):
                    progress("writing", done, total)
