"""BVH (Biovision hierarchy) reader and writer, pure numpy.

Reading keeps the file's own axes and units (conversion to world space happens in
``rig2wave.motion.source``): every joint may carry any subset of the six channels in any
order (position channels on non-root joints included); rotation channels compose in the
listed order, ``R = R_c0 @ R_c1 @ R_c2`` (BVH's intrinsic convention), degrees. A joint's
position channels *replace* its OFFSET for that frame. Keywords and channel names are read in any
case (``Joint``, ``End site``, ``XROTATION``: some exporters write them so); a one-frame pose file
may give ``Frame Time: 0`` (read as 30 fps). End Sites become leaf joints named
``<parent>_End`` (no channels); a joint name used twice is read as ``name.001``
(``meta["renamed_joints"]``). Every malformed input raises InputError naming the file and line.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rig2wave.errors import InputError
from rig2wave.io.files import write_text
from rig2wave.motion import rotations as rot

CHANNEL_NAMES = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
#: Channel values beyond these are rejected as corrupt (degrees; multiples of the skeleton size).
MAX_ABS_ROTATION_DEG = 1.0e4
MAX_POSITION_PER_SKELETON = 1.0e4


@dataclass
class BvhData:
    """A parsed BVH in the file's own axes and units.

    names: J joint names (End Sites as ``<parent>_End``); parents: (J,) int32 (-1 root);
    offsets: (J, 3) float64; channels: per joint the list of channel names;
    end_site: (J,) bool; frames: (F, C) float64 raw channel values in file order;
    frame_time: seconds per frame.
    """

    names: list[str]
    parents: np.ndarray
    offsets: np.ndarray
    channels: list[list[str]]
    end_site: np.ndarray
    frames: np.ndarray
    frame_time: float
    path: str = ""
    meta: dict = field(default_factory=dict)

    @property
    def num_frames(self) -> int:
        return int(self.frames.shape[0])

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    def channel_slices(self) -> list[slice]:
        out, c = [], 0
        for ch in self.channels:
            out.append(slice(c, c + len(ch)))
            c += len(ch)
        return out

    def local_transforms(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-frame local rotations (F, J, 3, 3) float64 and translations (F, J, 3) float64
        (the OFFSET, or the position channels where a joint has them), in file axes/units."""
        F, J = self.num_frames, len(self.names)
        R = np.broadcast_to(np.eye(3), (F, J, 3, 3)).copy()
        T = np.broadcast_to(self.offsets, (F, J, 3)).copy()
        for j, (chans, sl) in enumerate(zip(self.channels, self.channel_slices())):
            vals = self.frames[:, sl]
            order = "".join(c[0] for c in chans if c.endswith("rotation"))
            if order:
                rcols = [k for k, c in enumerate(chans) if c.endswith("rotation")]
                R[:, j] = rot.euler_to_matrix(np.radians(vals[:, rcols]), order)
            for k, c in enumerate(chans):
                if c.endswith("position"):
                    T[:, j, "XYZ".index(c[0])] = vals[:, k]
        return R, T


#: Hierarchy keywords in any case -> the spelling the parser compares with (joint names are read from the
#: raw line, so a joint named 'root' or 'End' keeps its name).
_KEYWORDS = {k.upper(): k for k in ("HIERARCHY", "ROOT", "JOINT", "End", "Site", "OFFSET", "CHANNELS")}
_CHANNELS_ANY_CASE = {c.upper(): c for c in CHANNEL_NAMES}


class _Tokens:
    """Whitespace tokens with their 1-based line numbers."""

    def __init__(self, lines: list[str], path: str) -> None:
        self.lines = lines
        self.path = path
        self.toks: list[tuple[str, int]] = []
        self.i = 0

    def fill(self, upto_line: int) -> None:
        for n in range(upto_line):
            for t in self.lines[n].replace("{", " { ").replace("}", " } ").split():
                self.toks.append((_KEYWORDS.get(t.upper(), t), n + 1))

    def error(self, msg: str, line: int | None = None) -> InputError:
        if line is None:
            line = self.toks[self.i][1] if self.i < len(self.toks) else len(self.lines)
        return InputError(f"BVH file '{self.path}', line {line}: {msg}")

    def peek(self) -> str | None:
        return self.toks[self.i][0] if self.i < len(self.toks) else None

    def next(self, what: str) -> tuple[str, int]:
        if self.i >= len(self.toks):
            raise self.error(f"file ends while reading {what}; the file is truncated or malformed")
        t = self.toks[self.i]
        self.i += 1
        return t

    def expect(self, word: str, what: str) -> int:
        t, line = self.next(what)
        if t != word:
            raise self.error(f"expected '{word}' ({what}) but found '{t}'", line)
        return line

    def number(self, what: str) -> float:
        t, line = self.next(what)
        try:
            v = float(t)
        except ValueError:
            raise self.error(f"expected a number ({what}) but found '{t}'", line) from None
        if not np.isfinite(v):
            raise self.error(f"{what} is {t}; it must be a finite number", line)
        return v


#: Hierarchy lines read before MOTION at most (a 2000-joint skeleton needs ~10,000).
MAX_HIERARCHY_LINES = 200_000


def _decode(raw: bytes) -> str:
    """A hierarchy line: UTF-8, else Shift-JIS (cp932: MikuMikuDance converters write Japanese joint names so),
    else UTF-8 with replacement characters."""
    for enc in ("utf-8", "cp932"):
        try:
            return raw.decode(enc)
        except UnicodeDecodeError:
            pass
    return raw.decode("utf-8", errors="replace")


def _read_hierarchy(f, path: Path) -> tuple[list[str], bool]:
    """The lines up to (excluding) the MOTION line, and whether a MOTION line was found; bounded."""
    lines: list[str] = []
    for raw in f:
        line = _decode(raw)
        if not lines:
            line = line.lstrip("\ufeff")
        if line.strip().upper().startswith("MOTION"):
            return [l.rstrip("\r\n") for l in lines], True
        lines.append(line)
        if len(lines) > MAX_HIERARCHY_LINES:
            raise InputError(f"BVH file '{path}': no MOTION section in the first {MAX_HIERARCHY_LINES} lines; "
                             f"the file is not a BVH or its hierarchy is too large")
    return [l.rstrip("\r\n") for l in lines], False


def parse_bvh(path: str | Path, frames_wanted=None) -> BvhData:
    """Read and validate a BVH file (hierarchy and motion) -> BvhData in file axes/units.

    ``frames_wanted(declared, frame_time) -> int | None``: called once the MOTION header is read,
    before any frame; it may raise (a clip refused from its header) or return how many leading
    frames to read (None: all). Only those frames are read and checked: ``--end 10`` on a
    100,000-frame file reads 10-odd lines. The hierarchy is parsed iteratively (any depth).
    """
    path = Path(path)
    try:
        f = open(path, "rb")
    except OSError as exc:
        raise InputError(f"BVH file '{path}' cannot be read: {exc.strerror or exc}") from None
    with f:
        try:
            return _parse(f, path, frames_wanted)
        except OSError as exc:
            raise InputError(f"BVH file '{path}' cannot be read: {exc.strerror or exc}") from None


def _parse(f, path: Path, frames_wanted) -> BvhData:
    lines, has_motion = _read_hierarchy(f, path)
    first_line = next((l for l in lines if l.strip()), "")
    if not first_line.strip().upper().startswith("HIERARCHY") and "HIERARCHY" not in "".join(lines)[:200]:
        raise InputError(f"BVH file '{path}' does not start with HIERARCHY; is it a BVH file?")
    if not has_motion:
        raise InputError(f"BVH file '{path}' has no MOTION section; the file is truncated or malformed")
    motion_line = len(lines)
    tk = _Tokens(lines, str(path))
    tk.fill(motion_line)

    names: list[str] = []
    seen: set[str] = set()
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[list[str]] = []
    end_site: list[bool] = []

    tk.expect("HIERARCHY", "the header")
    t, line = tk.next("the root joint")
    if t != "ROOT":
        raise tk.error(f"expected 'ROOT' but found '{t}'", line)

    def joint_name(line: int, keyword: str) -> str:
        raw = lines[line - 1].strip()
        name = raw[len(keyword):].replace("{", "").strip()
        # consume the tokens of the name on this line
        while tk.i < len(tk.toks) and tk.toks[tk.i][1] == line and tk.toks[tk.i][0] != "{":
            tk.i += 1
        if not name:
            raise tk.error(f"{keyword} without a name", line)
        return name

    open_joints: list[tuple[int, str, bool]] = []  # the joints whose block is open: (index, name, End Site)
    renamed: dict[str, str] = {}  # a repeated joint name -> 'name.001', ... (as Blender's importer does)

    def open_joint(name: str, parent: int, line: int, is_end: bool) -> None:
        """Read a joint's header (name, '{', OFFSET, CHANNELS) and open its block."""
        j = len(names)
        if name in seen:  # e.g. 'Thumb1' below both hands, or a joint named like another's End Site
            base, k = name, 1
            while f"{base}.{k:03d}" in seen:
                k += 1
            name = f"{base}.{k:03d}"
            renamed[name] = base
        seen.add(name)
        names.append(name)
        parents.append(parent)
        end_site.append(is_end)
        tk.expect("{", f"the block of joint '{name}'")
        tk.expect("OFFSET", f"the OFFSET of joint '{name}'")
        offsets.append([tk.number(f"OFFSET of '{name}'") for _ in range(3)])
        chans: list[str] = []
        if is_end:
            channels.append(chans)
        elif tk.peek() != "CHANNELS":
            raise tk.error(f"joint '{name}' has no CHANNELS line (missing channels); every ROOT and JOINT "
                           f"needs one, e.g. 'CHANNELS 3 Zrotation Xrotation Yrotation'")
        else:
            tk.next("CHANNELS")
            cline = tk.toks[tk.i - 1][1]
            n = tk.number(f"channel count of '{name}'")
            if n != int(n) or not 0 <= n <= 6:
                raise tk.error(f"joint '{name}' declares {n} channels; 0 to 6 are allowed", cline)
            for _ in range(int(n)):
                c, cl = tk.next(f"the channels of '{name}'")
                c = _CHANNELS_ANY_CASE.get(c.upper(), c)
                if c not in CHANNEL_NAMES:
                    raise tk.error(f"joint '{name}' has unknown channel '{c}' (or fewer channels than "
                                   f"declared); valid channels are {', '.join(CHANNEL_NAMES)}", cl)
                if c in chans:
                    raise tk.error(f"joint '{name}' lists channel '{c}' twice", cl)
                chans.append(c)
            channels.append(chans)
        open_joints.append((j, name, is_end))

    open_joint(joint_name(line, "ROOT"), -1, line, False)
    while open_joints:  # one loop over the tokens, no recursion: any depth of hierarchy
        j, name, is_end = open_joints[-1]
        t, ln = tk.next(f"the block of joint '{name}'")
        if t == "}":
            open_joints.pop()
        elif is_end:
            raise tk.error(f"unexpected '{t}' inside the End Site of '{names[parents[j]]}'", ln)
        elif t == "JOINT":
            open_joint(joint_name(ln, "JOINT"), j, ln, False)
        elif t == "End":
            tk.expect("Site", "'End Site'")
            open_joint(f"{name}_End", j, ln, True)
        else:
            raise tk.error(f"unexpected '{t}' in the block of joint '{name}' "
                           f"(expected JOINT, End Site or '}}')", ln)
    if tk.peek() == "ROOT":
        raise tk.error("the file has several ROOT joints; rig2wave reads one skeleton per BVH file. "
                       "Split the file, or export a single skeleton")
    if tk.peek() is not None:
        raise tk.error(f"unexpected '{tk.peek()}' after the hierarchy")

    # ---------------------------------------------------------------- motion section
    n_ch = sum(len(c) for c in channels)
    mline = motion_line + 1
    header = [raw.decode("utf-8", errors="replace") for _, raw in zip(range(2), f)]
    if len(header) < 2:
        raise InputError(f"BVH file '{path}', line {mline}: MOTION must be followed by 'Frames: N' and "
                         f"'Frame Time: T'; the file is truncated")
    frames_line, time_line = header[0].replace(":", ": ").split(), header[1].replace(":", ": ").split()
    try:
        if frames_line[0].lower() != "frames:":
            raise ValueError
        declared = float(frames_line[1])
        if declared != int(declared):
            raise ValueError
        declared = int(declared)
    except (ValueError, IndexError):
        raise InputError(f"BVH file '{path}', line {mline + 1}: expected 'Frames: N' but found "
                         f"'{header[0].strip()}'") from None
    try:
        if [w.lower() for w in time_line[:2]] != ["frame", "time:"]:
            raise ValueError
        frame_time = float(time_line[2])
    except (ValueError, IndexError):
        raise InputError(f"BVH file '{path}', line {mline + 2}: expected 'Frame Time: T' but found "
                         f"'{header[1].strip()}'") from None
    if declared <= 0:
        raise InputError(f"BVH file '{path}', line {mline + 1}: the motion has {declared} frames; "
                         f"a BVH needs at least one frame")
    if declared == 1 and frame_time == 0.0:  # a pose: one frame, no duration
        frame_time = 1.0 / 30.0
    if not np.isfinite(frame_time) or not 1e-3 <= frame_time <= 10.0:
        raise InputError(f"BVH file '{path}', line {mline + 2}: Frame Time {time_line[2]} s is not a valid "
                         f"frame duration (expected e.g. 0.0333333 for 30 fps)")
    keep = None if frames_wanted is None else frames_wanted(declared, frame_time)
    keep = declared if keep is None else max(1, min(int(keep), declared))
    data_idx: list[int] = []  # 0-based line numbers of the frames read
    rows: list[list[str]] = []
    n = motion_line + 2
    for raw in f:
        n += 1
        r = raw.split()
        if not r:
            continue
        if len(rows) == keep:
            if keep < declared:
                break  # the frames beyond the ones used are not read
            raise InputError(f"BVH file '{path}', line {n + 1}: more frame lines than the "
                             f"{declared} declared on line {mline + 1}; fix the 'Frames:' count")
        data_idx.append(n)
        rows.append([v.decode("utf-8", errors="replace") for v in r])
    if len(rows) < keep:
        raise InputError(f"BVH file '{path}': declares {declared} frames but holds only {len(rows)} "
                         f"frame lines; the file is truncated")
    in_file, declared = declared, keep
    for n, r in zip(data_idx, rows):
        if len(r) != n_ch:
            raise InputError(f"BVH file '{path}', line {n + 1}: {len(r)} values but the hierarchy declares "
                             f"{n_ch} channels; the file is truncated or malformed")
    try:
        frames = np.array(rows, dtype=np.float64).reshape(declared, n_ch)
    except ValueError:
        for n, r in zip(data_idx, rows):
            for v in r:
                try:
                    float(v)
                except ValueError:
                    hint = ""
                    try:
                        float(v.replace(",", "."))
                        hint = ("; the file writes decimal commas: export it with '.' as the decimal separator "
                                "(an English locale), or replace ',' by '.'")
                    except ValueError:
                        pass
                    raise InputError(f"BVH file '{path}', line {n + 1}: '{v}' is not a number{hint}") from None
        raise
    data = BvhData(names, np.array(parents, np.int32), np.array(offsets, np.float64), channels,
                   np.array(end_site, bool), frames, frame_time, str(path),
                   {"frames_in_file": in_file, **({"renamed_joints": renamed} if renamed else {})})
    _check_values(data, data_idx)
    return data


def _check_values(data: BvhData, data_idx: list[int]) -> None:
    """NaN/inf and absurd magnitudes -> InputError naming the line, joint and channel."""
    owner = [(data.names[j], c) for j, ch in enumerate(data.channels) for c in ch]
    size = max(float(np.abs(data.offsets).sum()), 1e-6)
    limit = np.array([MAX_POSITION_PER_SKELETON * size if c.endswith("position") else MAX_ABS_ROTATION_DEG
                      for _, c in owner])
    bad = ~np.isfinite(data.frames) | (np.abs(data.frames) > limit)
    if bad.any():
        f, c = np.argwhere(bad)[0]
        joint, chan = owner[c]
        v = data.frames[f, c]
        why = "is not a finite number" if not np.isfinite(v) else f"exceeds {limit[c]:g}"
        raise InputError(f"BVH file '{data.path}', line {data_idx[f] + 1} (frame {f}): {chan} of joint "
                         f"'{joint}' = {float(v)!r} {why}; the motion data are corrupt")


def write_bvh(path: str | Path, names: list[str], parents: np.ndarray, offsets: np.ndarray,
              rotations: np.ndarray, root_positions: np.ndarray, fps: float, order: str = "ZXY",
              end_site: np.ndarray | None = None, scale: float = 1.0) -> Path:
    """Write a BVH file atomically.

    offsets: (J, 3) rest offsets; rotations: (F, J, 3, 3) local rotations; root_positions:
    (F, 3); ``scale`` multiplies every length (e.g. 100 to write metres as centimetres).
    The root gets 6 channels (position then rotation in ``order``), other joints 3 rotation
    channels; joints flagged in ``end_site`` (leaves) are written as End Sites.
    """
    parents = np.asarray(parents)
    J = len(names)
    end_site = np.zeros(J, bool) if end_site is None else np.asarray(end_site, bool)
    children: list[list[int]] = [[] for _ in range(J)]
    for j in range(1, J):
        children[int(parents[j])].append(j)
    rot_ch = " ".join(f"{a}rotation" for a in order)
    out: list[str] = ["HIERARCHY"]
    joint_order: list[int] = []

    def emit(j: int, depth: int) -> None:
        ind = "\t" * depth
        o = np.asarray(offsets[j], np.float64) * scale
        if end_site[j]:
            out.extend([f"{ind}End Site", f"{ind}{{", f"{ind}\tOFFSET {o[0]:.6f} {o[1]:.6f} {o[2]:.6f}",
                        f"{ind}}}"])
            return
        out.append(f"{ind}{'ROOT' if parents[j] < 0 else 'JOINT'} {names[j]}")
        out.append(f"{ind}{{")
        out.append(f"{ind}\tOFFSET {o[0]:.6f} {o[1]:.6f} {o[2]:.6f}")
        if parents[j] < 0:
            out.append(f"{ind}\tCHANNELS 6 Xposition Yposition Zposition {rot_ch}")
        else:
            out.append(f"{ind}\tCHANNELS 3 {rot_ch}")
        joint_order.append(j)
        for c in children[j]:
            emit(c, depth + 1)
        out.append(f"{ind}}}")

    emit(0, 0)
    F = rotations.shape[0]
    eul = np.degrees(rot.matrix_to_euler(rotations[:, joint_order], order))  # (F, Jw, 3)
    cols = [np.asarray(root_positions, np.float64) * scale, eul.reshape(F, -1)]
    table = np.concatenate(cols, axis=1)
    out += ["MOTION", f"Frames: {F}", f"Frame Time: {1.0 / fps:.8f}"]
    body = "\n".join(" ".join(f"{v:.6f}" for v in row) for row in table)
    return write_text(path, "\n".join(out) + "\n" + body + "\n")
