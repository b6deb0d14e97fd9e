"""The lamella movies (Movies 3-4): every plate, in rows, drawn straight into pixels.

Layout: the plates are cut into rows of at most ``per_row`` (25) neighbours, stacked top
to bottom, each row to scale (lengths in units of the plate height L, the same scale in
every row), so a 100-plate array is four rows of 25 and every plate and meniscus is
visible.  Plates are coloured by the size of their bundle (the archived ``bundle_size``,
the same rule as every figure), menisci are red arcs with the liquid shaded below; the
header gives the scene, dimensionless time, largest bundle and a colour key, in fonts of
16-20 px.  Cell ``n`` lies between plates ``n`` and ``n + 1`` (periodic): the first plate
of the next row is repeated faintly at the end of each row to close its last cell.

Speed: frames are drawn with Pillow's ``ImageDraw`` (polygons and polylines, filled in C)
in the palette's colours, not by matplotlib: ~5 ms a frame for 100 plates instead of ~40 ms
for 32 with matplotlib's blitting.  A meniscus is :data:`N_ARC` points (a segment spans a
few pixels at 800 px for 25 plates a row); its 2-px line is three 1-px polylines offset by
one pixel right and down (Pillow's wide polylines draw a polygon per segment, ten times
the cost); coordinates go to Pillow as flat lists.

Writers: an H.264 MP4 through ``ffmpeg`` where it is on PATH (``shutil.which``), the RGB
frames piped raw; otherwise (or when ffmpeg fails) a looping GIF with one palette
(:func:`write_gif`).
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np

_BG = (255, 255, 255)
_LIQUID = (158, 202, 225)
_MENISCUS = (214, 39, 40)
_PLATE = (51, 51, 51)
_GHOST = (190, 190, 190)
_SUBSTRATE = (0, 0, 0)
_TEXT = (20, 20, 20)
#: bundle sizes 2, 3, ... (matplotlib's tab10 without its red, which the menisci use)
_BUNDLE = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (148, 103, 189), (140, 86, 75),
           (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207)]
_SS = 1  # supersampling factor (2: anti-aliased, 4x the drawing cost)
#: points of a meniscus arc in the movie (the figures use 24: they are drawn larger)
N_ARC = 7


def bundle_colour(size: int) -> tuple:
    """RGB of a plate whose bundle has ``size`` plates (dark grey for a single plate)."""
    return _PLATE if size <= 1 else _BUNDLE[(size - 2) % len(_BUNDLE)]


def _font(px: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=px)  # FreeType font bundled with Pillow >= 10.1
    except (TypeError, AttributeError, OSError):  # Pillow without FreeType: the small bitmap font
        return ImageFont.load_default()


class Layout:
    """Pixel geometry of the rows (all lengths in output pixels times ``_SS``)."""

    def __init__(self, n_plates: int, d: float, per_row: int = 25, width: int = 800):
        self.N, self.d = n_plates, d
        self.per_row = max(1, min(per_row, n_plates))
        self.rows = -(-n_plates // self.per_row)
        self.margin = 8 * _SS
        span = self.per_row * d + 0.8 * d  # world width of one row (L)
        self.scale = (width * _SS - self.margin - 12 * _SS) / span  # pixels per L
        self.row_h = int(round(1.32 * self.scale))
        self.header = 64 * _SS
        self.width = width * _SS
        h = self.header + self.rows * self.row_h + 8 * _SS
        self.height = h + (-h) % (2 * _SS)  # even output height (yuv420p)
        self.width += (-self.width) % (2 * _SS)

    def to_px(self, row: int, xy: np.ndarray) -> np.ndarray:
        """World points (..., 2) of row ``row`` (x measured from the row's first hinge) -> pixels."""
        x0 = self.margin + 0.3 * self.d * self.scale
        base = self.header + (row + 1) * self.row_h - 0.1 * self.scale  # the substrate's pixel row
        return np.stack([x0 + xy[..., 0] * self.scale, base - xy[..., 1] * self.scale], -1)


class _Frames:
    """The archived fields the frames need, read once."""

    def __init__(self, ds):
        f = lambda name: np.asarray(ds[name].values, float)  # noqa: E731
        self.d = float(ds["d"].values)
        self.theta, self.l1, self.l2, self.beta = f("theta"), f("L_wet_left"), f("L_wet_right"), f("half_angle")
        self.wet = np.asarray(ds["wet"].values).astype(bool)

    def geometry(self, k: int):
        """Plate tips (N, 2), meniscus arcs (N, A, 2) and liquid polygons (N, A + 2, 2) of every
        cell at output time ``k``, in world units with plate ``n``'s hinge at ``(n d, 0)``; wet (N,)."""
        from pipeline.figures.lamellae import meniscus_arcs

        th = self.theta[k]
        N = th.size
        arcs, h1, h2 = meniscus_arcs(th, np.nan_to_num(self.l1[k]), np.nan_to_num(self.l2[k]),
                                     np.nan_to_num(self.beta[k]), self.d, np.arange(N + 1), N_ARC)
        polys = np.concatenate([h1[:, None], arcs, h2[:, None]], 1)
        tips = np.stack([np.arange(N) * self.d + np.cos(th), np.sin(th)], -1)
        return tips, arcs, polys, self.wet[k]


#: the movie's palette (frames are drawn in these colours only, without anti-aliasing, so
#: they are palette images from the start: no quantisation for the GIF)
PALETTE = [_BG, _LIQUID, _MENISCUS, _PLATE, _GHOST, _SUBSTRATE, _TEXT, *_BUNDLE]


def _ink(rgb: tuple) -> int:
    return PALETTE.index(rgb)


def bundle_ink(size: int) -> int:
    """Palette index of a plate whose bundle has ``size`` plates."""
    return _ink(bundle_colour(size))


def _offsets(width: int) -> list:
    """Pixel offsets of the 1-px polylines that together draw a line ``width`` px wide."""
    return [np.array(o, float) for o in [(0, 0)] + [(i, 0) for i in range(1, width)] + [(0, i) for i in range(1, width)]]


def render_frames(ds, ks, per_row: int = 25, width: int = 800) -> list:
    """Palette frames (Pillow "P" images, :data:`PALETTE`) of output times ``ks``: every plate,
    in rows (see the module doc)."""
    from PIL import Image, ImageDraw

    t = np.asarray(ds["t"].values)
    ms = np.asarray(ds["max_bundle_size"].values)
    bsz = np.asarray(ds["bundle_size"].values) if "bundle_size" in ds else None
    d = float(ds["d"].values)
    N = int(ds.sizes["plate"])
    lay = Layout(N, d, per_row, width)
    big, mid, small = _font(20 * _SS), _font(16 * _SS), _font(14 * _SS)
    sc = str(ds.attrs.get("scene", "lamellae"))
    vd = float(ds["V_over_d_nominal"].values) if "V_over_d_nominal" in ds else float("nan")
    sizes = [int(s) for s in np.unique(bsz)] if bsz is not None else [1]
    lw_plate, lw_arc = max(2, int(0.035 * lay.scale)), max(2, int(0.022 * lay.scale))
    arc_offsets = _offsets(lw_arc)
    flat_pal = [c for rgb in PALETTE for c in rgb]
    txt_ink, liq, men, ghost = _ink(_TEXT), _ink(_LIQUID), _ink(_MENISCUS), _ink(_GHOST)

    # the static part: row labels, substrate lines, colour key
    static = Image.new("P", (lay.width, lay.height), _ink(_BG))
    static.putpalette(flat_pal)
    dr = ImageDraw.Draw(static)
    for r in range(lay.rows):
        a, b = r * lay.per_row, min(N, (r + 1) * lay.per_row) - 1
        (x0, y0), (x1, _) = lay.to_px(r, np.array([[-0.5 * d, 0.0], [(b - a + 1.5) * d, 0.0]]))
        dr.line([(x0, y0), (x1, y0)], fill=_ink(_SUBSTRATE), width=_SS)
        dr.text((4 * _SS, y0 - 1.12 * lay.scale), f"plates {a}-{b}", fill=txt_ink, font=small, anchor="lt")
    dr.text((6 * _SS, 8 * _SS), f"{sc}, V/d = {vd:.2f}, N = {N} (rows of {lay.per_row} plates, to scale)",
            fill=txt_ink, font=mid)
    x, y = 6 * _SS, 42 * _SS
    dr.text((x, y), "bundle size:", fill=txt_ink, font=small, anchor="lm")
    x += int(dr.textlength("bundle size: ", font=small))
    for s in sizes[:12]:
        dr.rectangle([x, y - 6 * _SS, x + 12 * _SS, y + 6 * _SS], fill=bundle_ink(s))
        dr.text((x + 16 * _SS, y), str(s), fill=txt_ink, font=small, anchor="lm")
        x += 16 * _SS + int(dr.textlength(f"{s}   ", font=small))

    fields = _Frames(ds)
    frames = []
    hinge = np.stack([np.arange(N) * d, np.zeros(N)], -1)
    for k in ks:
        k = int(k)
        tips, arcs, polys, wet = fields.geometry(k)
        ink = [bundle_ink(int(s)) for s in bsz[k]] if bsz is not None else [_ink(_PLATE)] * N
        im = static.copy()
        dr = ImageDraw.Draw(im)
        for r in range(lay.rows):
            a, b = r * lay.per_row, min(N, (r + 1) * lay.per_row)
            shift = np.array([a * d, 0.0])
            w = wet[a:b]
            if w.any():
                wj = np.flatnonzero(w)
                for poly in lay.to_px(r, polys[a:b][wj] - shift).reshape(wj.size, -1).tolist():
                    dr.polygon(poly, fill=liq)  # (one polygon for the row costs more: Pillow's fill is edges x rows)
                # the menisci of consecutive wet cells are one polyline: the link from one
                # cell's right contact point to the next cell's left one runs along the plate
                # between them, which is drawn over it below
                A = lay.to_px(r, arcs[a:b] - shift)
                edges = np.flatnonzero(np.diff(np.concatenate([[0], w.astype(np.int8), [0]])))
                for s0, s1 in zip(edges[0::2], edges[1::2]):
                    run = A[s0:s1].reshape(-1, 2)
                    for off in arc_offsets:  # a line lw_arc px wide: 1-px lines offset by a pixel
                        dr.line((run + off).ravel().tolist(), fill=men, width=1)
            nxt = b % N  # the next row's first plate closes this row's last cell
            th_n = tips[nxt] - hinge[nxt]
            g = lay.to_px(r, np.array([[(b - a) * d, 0.0], [(b - a) * d + th_n[0], th_n[1]]])).ravel().tolist()
            dr.line(g, fill=ghost, width=lw_plate)
            seg = lay.to_px(r, np.stack([hinge[a:b], tips[a:b]], 1) - shift).reshape(b - a, 4).tolist()
            for j in range(b - a):
                dr.line(seg[j], fill=ink[a + j], width=lw_plate)
        txt = f"t = {t[k]:8.2f} tau_m    largest bundle {int(ms[k])}"
        dr.text((lay.width - 8 * _SS, 8 * _SS), txt, fill=txt_ink, font=big, anchor="ra")
        frames.append(im)
    return frames


def write_gif(out: Path, frames, fps: float, colors: int = 64) -> Path:
    """Write RGB ``frames`` as a looping GIF showing each for ``1 / fps`` s.

    One palette for the whole movie (median cut of the first, middle and last frames,
    without dithering): the frames are flat colours and anti-aliased edges, and a palette per
    frame (what generic GIF writers compute) costs far more time.
    """
    from PIL import Image

    if frames and all(isinstance(f, Image.Image) and f.mode == "P" for f in frames):
        # palette frames (render_frames): written as they are; ``optimize`` trims the palette to
        # the colours used: the same pixels, a file about 2.7x smaller, in about the same time
        images = list(frames)
        images[0].save(out, save_all=True, append_images=images[1:], duration=int(round(1000.0 / fps)),
                       loop=0, optimize=True)
        return Path(out)
    frames = [np.ascontiguousarray(f, dtype=np.uint8) for f in frames]
    if not frames:
        raise ValueError("write_gif: no frames")
    probe = np.concatenate([frames[0], frames[len(frames) // 2], frames[-1]], axis=0)
    palette = Image.fromarray(probe).quantize(colors=colors, method=Image.Quantize.MEDIANCUT)
    images = [Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
    images[0].save(out, save_all=True, append_images=images[1:], duration=int(round(1000.0 / fps)),
                   loop=0, optimize=False)
    return Path(out)


def write_mp4(out: Path, frames, fps: float, ffmpeg: str) -> Path:
    """Pipe RGB ``frames`` (even width and height) to ``ffmpeg`` as raw video; H.264, yuv420p."""
    frames = [np.asarray(f.convert("RGB")) if hasattr(f, "convert") else f for f in frames]
    h, w = frames[0].shape[:2]
    cmd = [ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}",
           "-r", f"{fps:g}", "-i", "-", "-an", "-c:v", "libx264", "-pix_fmt", "yuv420p",
           "-movflags", "+faststart", str(out)]
    data = b"".join(np.ascontiguousarray(f, dtype=np.uint8).tobytes() for f in frames)
    res = subprocess.run(cmd, input=data, capture_output=True)
    if res.returncode or not Path(out).exists():
        raise OSError(f"ffmpeg exit status {res.returncode}: {res.stderr.decode(errors='replace').strip()[-300:]}")
    return Path(out)


def write_movie(out_stem: Path, frames, fps: float) -> Path:
    """``out_stem``.mp4 through ffmpeg where it is installed, else (or if it fails) ``out_stem``.gif."""
    import logging

    out_stem = Path(out_stem)
    ffmpeg = shutil.which("ffmpeg")
    if ffmpeg:
        try:
            return write_mp4(out_stem.with_suffix(".mp4"), frames, fps, ffmpeg)
        except OSError as err:
            logging.getLogger("pipeline").warning("movie: ffmpeg failed (%s); writing a GIF instead", err)
            out_stem.with_suffix(".mp4").unlink(missing_ok=True)
    return write_gif(out_stem.with_suffix(".gif"), frames, fps)
