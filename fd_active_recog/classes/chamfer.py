"""Oriented chamfer matching of silhouettes (method C, paper 002 equations (5) and (9); Shotton et al. 2008).

The verification step of method C scores a query silhouette S^q against the projected silhouette W of a
candidate mesh with the oriented chamfer distance (OCM) and turns it into a likelihood (paper eq. (5)):

    P(S^q | x_S, x_A, gamma, M) = exp(-OCM(mu_W, S^q) / (2 sigma^2)) / (Z_S sqrt(det(I + sigma^-2 Sigma_W))).

Edges and orientations. The edge points of a silhouette are the pixels of its outer contour
(`cv2.findContours`, RETR_EXTERNAL, CHAIN_APPROX_NONE). The orientation of point i of a closed contour
p_0 .. p_{n-1} is the direction of the box-smoothed tangent  t_i = p_{i+k} - p_{i-k}  (indices modulo n;
the sum of the 2k unit steps around i), taken modulo pi:  phi_i = atan2(t_i,y, t_i,x) mod pi  in [0, pi).

Orientation channels (paper section 4.2, N_ch = 8). [0, pi) is cut into N_ch equal bins; channel c holds the
query edge points whose orientation falls in bin c (optionally also the neighbouring bin when the orientation
is within `overlap` radians of the border, as the paper does), and DT_c is the Euclidean distance transform to
them. The paper's OCM (eq. (9)) sums, channel by channel, the distance of each template edge point to the
nearest query edge point *of the same channel*:

    OCM(S^G, S^q) = 1/N_ch sum_t sum_{s in S^G_t} min_{s' in S^q_t} ||s - s'||    (eq. (9), text garbled).

Cost implemented (`oriented_chamfer`). The extraction of eq. (9) is garbled, so the cost is Shotton, Blake &
Cipolla (PAMI 2008)'s oriented chamfer distance, whose location term reads the distance in the template
point's own channel and its `spread` neighbours (the paper's channel scheme, made tolerant to bin borders).
For template points x_t (t = 1..T) with orientations phi_t, placed in the query image:

    d_loc(t)    = min(min_{|c - c_t| <= spread} DT_c(x_t), tau) / tau                   in [0, 1]
    d_orient(t) = (2 / pi) |phi_t - phi(ADT(x_t))|_pi                                  in [0, 1]
    d(T)        = 1/T sum_t [(1 - lam) d_loc(t) + lam d_orient(t)]                    (Shotton eq. (2))

with c_t the channel of phi_t (channels modulo N_ch), ADT(x) the query edge point nearest to x (over all
channels), and |a - b|_pi = min(|a - b| mod pi, pi - |a - b| mod pi) the difference of two orientations.
spread=None uses the plain distance transform DT (Shotton's d_cham,tau exactly); lam=0 and spread=None is the
classic truncated chamfer distance. Template points outside the query image cost 1 (the maximum).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

from ..errors import ConfigError, ImageError

# Box half-width (contour steps) of the tangent estimate.
DEFAULT_STEP = 3


def _binary_mask(mask: np.ndarray, what: str = "silhouette mask") -> np.ndarray:
    """The mask as a C-contiguous uint8 0/1 image; raises ImageError if it is not 2-D or has no foreground."""
    m = np.asarray(mask)
    if m.ndim != 2 or m.size == 0:
        raise ImageError(f"a {what} must be a non-empty 2-D array, got shape {m.shape}")
    m = np.ascontiguousarray(m != 0, dtype=np.uint8)
    if not m.any():
        raise ImageError(f"the {what} is empty (no foreground pixel): it has no contour to match")
    return m


def _orientation_difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a - b|_pi: the difference of two orientations modulo pi, in [0, pi/2]."""
    d = np.mod(np.abs(a - b), np.pi)
    return np.minimum(d, np.pi - d)


def edge_orientations(mask: np.ndarray, step: int = DEFAULT_STEP) -> tuple[np.ndarray, np.ndarray]:
    """Outer-contour points (N, 2) as (x, y) and their orientations phi_i = atan2(p_{i+k} - p_{i-k}) mod pi."""
    m = _binary_mask(mask)
    if int(step) != step or step < 1:
        raise ConfigError(f"the tangent step must be a whole number >= 1, got {step!r}")
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    points, angles = [], []
    for c in contours:
        p = c.reshape(-1, 2).astype(np.float64)
        t = np.roll(p, -step, axis=0) - np.roll(p, step, axis=0)
        points.append(p)
        angles.append(np.arctan2(t[:, 1], t[:, 0]))
    pts = np.concatenate(points)
    phi = np.mod(np.concatenate(angles), np.pi)
    phi[phi >= np.pi] = 0.0  # mod can round up to pi itself
    return pts, phi


def orientation_channels(angles: np.ndarray, channels: int = 8) -> np.ndarray:
    """The channel c = floor(phi N_ch / pi) mod N_ch of each orientation phi in [0, pi)."""
    return np.floor(np.asarray(angles) * (channels / np.pi)).astype(np.int64) % channels


@dataclass(frozen=True)
class OrientedDistanceTransform:
    """Per-channel distance transforms DT_c (C, H, W), the plain DT (H, W) and the nearest edge's orientation."""

    channels: np.ndarray  # (C, H, W) float32: distance to the nearest edge point of channel c
    distance: np.ndarray  # (H, W) float32: distance to the nearest edge point of any channel
    nearest_angle: np.ndarray  # (H, W) float32: orientation of that nearest edge point, phi(ADT(x))

    @property
    def n_channels(self) -> int:
        """Number of orientation channels N_ch."""
        return int(self.channels.shape[0])

    @property
    def shape(self) -> tuple[int, int]:
        """Image size (H, W)."""
        return int(self.distance.shape[0]), int(self.distance.shape[1])

    @classmethod
    def of(cls, mask: np.ndarray, channels: int = 8, overlap: float = 0.0,
           step: int = DEFAULT_STEP) -> OrientedDistanceTransform:
        """The oriented distance transform of a silhouette's outer-contour edges (paper section 4.2, N_ch = 8)."""
        if int(channels) != channels or channels < 1:
            raise ConfigError(f"the number of orientation channels must be a whole number >= 1, got {channels!r}")
        width = np.pi / channels
        if not 0.0 <= overlap < width / 2:
            raise ConfigError(f"the channel overlap must be in [0, {width / 2:.4g}) radians, got {overlap!r}")
        m = _binary_mask(mask)
        H, W = m.shape
        pts, phi = edge_orientations(m, step)
        x, y = pts[:, 0].astype(np.int64), pts[:, 1].astype(np.int64)
        chan = orientation_channels(phi, channels)
        edges = np.zeros((channels, H, W), dtype=bool)
        edges[chan, y, x] = True
        if overlap > 0:  # near a bin border an edge point also belongs to the neighbouring channel
            frac = phi - chan * width
            low, high = frac < overlap, frac > width - overlap
            edges[(chan[low] - 1) % channels, y[low], x[low]] = True
            edges[(chan[high] + 1) % channels, y[high], x[high]] = True
        far = np.float32(np.hypot(H, W))  # farther than any in-image distance: a channel with no edge
        dts = np.full((channels, H, W), far, dtype=np.float32)
        for c in range(channels):
            if edges[c].any():
                dts[c] = cv2.distanceTransform((~edges[c]).view(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        any_edge = edges.any(axis=0)
        distance = cv2.distanceTransform((~any_edge).view(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        angle_img = np.zeros((H, W), dtype=np.float32)
        angle_img[y, x] = phi
        iy, ix = ndimage.distance_transform_edt(~any_edge, return_distances=False, return_indices=True)
        return cls(channels=dts, distance=distance.astype(np.float32), nearest_angle=angle_img[iy, ix])


def stack_templates(templates: Sequence[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Concatenate (points, angles) templates into (points (N, 2), angles (N,), offsets (B + 1,))."""
    if len(templates) == 0:
        raise ConfigError("at least one template is needed")
    pts = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p, _ in templates]
    ang = [np.asarray(a, dtype=np.float64).reshape(-1) for _, a in templates]
    offsets = np.concatenate([[0], np.cumsum([len(p) for p in pts])]).astype(np.int64)
    return np.concatenate(pts), np.concatenate(ang), offsets


def _template_ids(points: np.ndarray, angles: np.ndarray, offsets: np.ndarray | None,
                  lengths: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, int]:
    """Flatten the template input to (points (N, 2), angles (N,), template id per point or None, B)."""
    P = np.asarray(points, dtype=np.float64)
    A = np.asarray(angles, dtype=np.float64)
    if P.ndim == 3:  # padded batch (B, M, 2) with (B, M) angles
        B, M = P.shape[:2]
        if P.shape[2] != 2 or A.shape != (B, M):
            raise ConfigError(f"padded templates must be (B, M, 2) points and (B, M) angles, got {P.shape}, {A.shape}")
        if offsets is not None:
            raise ConfigError("offsets are for concatenated templates; padded templates take lengths")
        n = np.full(B, M, dtype=np.int64) if lengths is None else np.asarray(lengths, dtype=np.int64).reshape(-1)
        if n.shape != (B,) or (n < 0).any() or (n > M).any():
            raise ConfigError(f"lengths must be {B} whole numbers in [0, {M}], got {lengths!r}")
        valid = np.arange(M)[None, :] < n[:, None]
        ids = np.broadcast_to(np.arange(B)[:, None], (B, M))[valid]
        return P[valid], A[valid], ids, B
    if P.ndim != 2 or P.shape[1] != 2 or A.shape != (P.shape[0],):
        raise ConfigError(f"template points must be (N, 2) with (N,) angles, got {P.shape} and {A.shape}")
    if lengths is not None:
        raise ConfigError("lengths are for padded (B, M, 2) templates; concatenated templates take offsets")
    if offsets is None:
        return P, A, None, 1
    off = np.asarray(offsets, dtype=np.int64).reshape(-1)
    if off.size < 2 or off[0] != 0 or off[-1] != len(P) or (np.diff(off) < 0).any():
        raise ConfigError(f"offsets must rise from 0 to the number of points {len(P)}, got {offsets!r}")
    ids = np.repeat(np.arange(off.size - 1), np.diff(off))
    return P, A, ids, off.size - 1


def _check_cost_parameters(lam: float, tau: float, spread: int | None) -> None:
    if not 0.0 <= lam <= 1.0:
        raise ConfigError(f"the orientation weight lam must be in [0, 1], got {lam!r}")
    if not tau > 0:
        raise ConfigError(f"the truncation tau must be > 0, got {tau!r}")
    if spread is not None and (int(spread) != spread or spread < 0):
        raise ConfigError(f"the channel spread must be None or a whole number >= 0, got {spread!r}")


def point_costs(points: np.ndarray, angles: np.ndarray, odt: OrientedDistanceTransform, lam: float = 0.5,
                tau: float = 20.0, spread: int | None = 1) -> np.ndarray:
    """Per-point oriented chamfer cost (1 - lam) d_loc + lam d_orient (Shotton 2008 eq. (2), paper eq. (9))."""
    _check_cost_parameters(lam, tau, spread)
    P = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    phi = np.mod(np.asarray(angles, dtype=np.float64).reshape(-1), np.pi)
    H, W = odt.shape
    x, y = np.rint(P[:, 0]).astype(np.int64), np.rint(P[:, 1]).astype(np.int64)
    inside = (x >= 0) & (x < W) & (y >= 0) & (y < H)
    pix = np.clip(y, 0, H - 1) * W + np.clip(x, 0, W - 1)
    if spread is None:
        d = odt.distance.reshape(-1)[pix]
    else:
        C = odt.n_channels
        chans = (orientation_channels(phi, C)[:, None] + np.arange(-spread, spread + 1)[None, :]) % C
        d = odt.channels.reshape(-1)[chans * (H * W) + pix[:, None]].min(axis=1)
    loc = np.minimum(d, tau) / tau
    cost = (1.0 - lam) * loc
    if lam > 0:
        cost = cost + lam * (2.0 / np.pi) * _orientation_difference(phi, odt.nearest_angle.reshape(-1)[pix])
    return np.where(inside, cost, 1.0)


def oriented_chamfer(points: np.ndarray, angles: np.ndarray, odt: OrientedDistanceTransform, lam: float = 0.5,
                     tau: float = 20.0, spread: int | None = 1, offsets: np.ndarray | None = None,
                     lengths: np.ndarray | None = None) -> float | np.ndarray:
    """Oriented chamfer cost d = 1/T sum_t [(1-lam) d_loc + lam d_orient] of templates in the query (Shotton eq. 2).

    `points` are template edge points (x, y) in query pixel coordinates and `angles` their orientations in
    [0, pi). One template: (N, 2) and (N,) give a float. A batch, scored with one gather, is either
    concatenated (N, 2), (N,) with `offsets` (B + 1,) (template b is rows offsets[b]:offsets[b+1], see
    `stack_templates`) or padded (B, M, 2), (B, M) with optional `lengths` (B,); both give a (B,) array.
    """
    P, A, ids, B = _template_ids(points, angles, offsets, lengths)
    per = point_costs(P, A, odt, lam=lam, tau=tau, spread=spread)
    if ids is None:
        if per.size == 0:
            raise ConfigError("the template has no points")
        return float(per.mean())
    counts = np.bincount(ids, minlength=B)
    if (counts == 0).any():
        raise ConfigError(f"template {int(np.argmin(counts))} has no points")
    return np.bincount(ids, weights=per, minlength=B) / counts


def chamfer_likelihood(cost: float | np.ndarray, sigma: float,
                       cov: np.ndarray | None = None) -> float | np.ndarray:
    """exp(-OCM / (2 sigma^2)) / sqrt(det(I + sigma^-2 Sigma_W)): the silhouette likelihood (paper eq. (5)), Z_S = 1."""
    if not sigma > 0:
        raise ConfigError(f"the likelihood width sigma must be > 0, got {sigma!r}")
    c = np.asarray(cost, dtype=np.float64)
    out = np.exp(-c / (2.0 * sigma**2))
    if cov is not None:
        S = np.atleast_2d(np.asarray(cov, dtype=np.float64))
        if S.ndim != 2 or S.shape[0] != S.shape[1]:
            raise ConfigError(f"the silhouette covariance must be a square matrix, got shape {S.shape}")
        sign, logdet = np.linalg.slogdet(np.eye(S.shape[0]) + S / sigma**2)
        if sign <= 0:
            raise ConfigError("I + Sigma_W / sigma^2 must be positive definite")
        out = out * np.exp(-0.5 * logdet)
    return float(out) if out.ndim == 0 else out


def mask_chamfer(a: np.ndarray, b: np.ndarray, lam: float = 0.5, tau: float = 20.0, spread: int | None = 1,
                 channels: int = 8) -> float:
    """Symmetric oriented chamfer cost (d(a -> b) + d(b -> a)) / 2 of two masks in one pixel frame (Shotton eq. 2)."""
    ma, mb = _binary_mask(a, "first mask"), _binary_mask(b, "second mask")
    pa, fa = edge_orientations(ma)
    pb, fb = edge_orientations(mb)
    ab = oriented_chamfer(pa, fa, OrientedDistanceTransform.of(mb, channels), lam=lam, tau=tau, spread=spread)
    ba = oriented_chamfer(pb, fb, OrientedDistanceTransform.of(ma, channels), lam=lam, tau=tau, spread=spread)
    return 0.5 * (float(ab) + float(ba))


def oriented_chamfer_to_edges(points: np.ndarray, angles: np.ndarray, edge_points: np.ndarray,
                              edge_angles: np.ndarray, lam: float = 0.5, tau: float = 20.0, spread: int | None = 1,
                              channels: int = 8) -> float:
    """`oriented_chamfer` of points in the oriented distance transform of another silhouette's edges, from the
    edge points themselves (Shotton eq. 2).

    The same cost as building `OrientedDistanceTransform` of the edges' mask and looking the points up in it,
    for points inside that image, except where two edge points tie for nearest with different orientations
    (the transform keeps one of them; here the first in the edges' order): for a few hundred edge points an
    exhaustive search costs less than the nine distance transforms.
    """
    from .chamfer_kernel import nearest_edges  # numba, loaded by the first fit

    _check_cost_parameters(lam, tau, spread)
    P = np.rint(np.asarray(points, dtype=np.float64).reshape(-1, 2))
    E = np.rint(np.asarray(edge_points, dtype=np.float64).reshape(-1, 2))
    if len(P) == 0 or len(E) == 0:
        raise ConfigError("both point sets need at least one point")
    if len(angles) != len(P) or len(edge_angles) != len(E):
        raise ConfigError("each point set needs one orientation per point")
    phi = np.mod(np.asarray(angles, dtype=np.float64).reshape(-1), np.pi)
    psi = np.mod(np.asarray(edge_angles, dtype=np.float64).reshape(-1), np.pi)
    nearest, d2 = nearest_edges(P, orientation_channels(phi, channels), E, orientation_channels(psi, channels),
                                int(channels), -1 if spread is None else int(spread))
    d = np.sqrt(d2)
    cost = (1.0 - lam) * np.minimum(d, tau) / tau
    if lam > 0:
        cost = cost + lam * (2.0 / np.pi) * _orientation_difference(phi, psi[nearest])
    return float(cost.mean())
