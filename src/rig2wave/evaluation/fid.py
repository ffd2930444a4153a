"""Fréchet Inception Distance from pool3 features (numpy / scipy, float64; no torch).

FID (Heusel et al. 2017) between two Gaussians fitted to feature sets X (N, D) and Y (M, D):

    FID = ||mu_X - mu_Y||^2 + Tr(S_X + S_Y - 2 (S_X S_Y)^(1/2))

computed as pytorch-fid does: ``np.cov(rowvar=False)`` (N - 1 normalisation), ``scipy.linalg.sqrtm`` of the
product; if that is not finite, eps = 1e-6 is added to both diagonals and it is recomputed; an imaginary part
above 1e-3 is an error, smaller ones are dropped.

A set of one image (the paper's single reference drawing per clip) has no spread: its covariance is taken as
0 (the Dirac at its feature), so FID(frames, {ref}) = ||mu - f_ref||^2 + Tr(S_frames), the 2-Wasserstein
distance between the frames' Gaussian and that point; identical inputs still give 0.
"""

from __future__ import annotations

import warnings

import numpy as np

from rig2wave.errors import InputError

SQRTM_EPS = 1e-6


def feature_stats(features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, D) features -> mu (D,) and Sigma (D, D), float64 (Sigma = 0 for N = 1)."""
    f = np.asarray(features, dtype=np.float64)
    if f.ndim != 2 or f.shape[0] < 1:
        raise InputError(f"FID needs at least one feature vector, got an array of shape {f.shape}")
    mu = f.mean(axis=0)
    sigma = np.cov(f, rowvar=False) if f.shape[0] > 1 else np.zeros((f.shape[1], f.shape[1]))
    return mu, np.atleast_2d(sigma)


def frechet_distance(mu1: np.ndarray, sigma1: np.ndarray, mu2: np.ndarray, sigma2: np.ndarray) -> float:
    """The Fréchet distance of N(mu1, sigma1) and N(mu2, sigma2) (pytorch-fid's algorithm, float64)."""
    from scipy import linalg

    mu1, mu2 = np.atleast_1d(np.asarray(mu1, np.float64)), np.atleast_1d(np.asarray(mu2, np.float64))
    s1, s2 = np.atleast_2d(np.asarray(sigma1, np.float64)), np.atleast_2d(np.asarray(sigma2, np.float64))
    if mu1.shape != mu2.shape or s1.shape != s2.shape:
        raise InputError(f"FID statistics differ in size ({mu1.shape} vs {mu2.shape}); use one feature network")
    diff = mu1 - mu2
    with warnings.catch_warnings():  # singular products (fewer images than dimensions) are expected
        warnings.simplefilter("ignore", linalg.LinAlgWarning)
        covmean = linalg.sqrtm(s1 @ s2)
        if not np.isfinite(covmean).all():
            offset = np.eye(s1.shape[0]) * SQRTM_EPS
            covmean = linalg.sqrtm((s1 + offset) @ (s2 + offset))
    if np.iscomplexobj(covmean):
        if not np.allclose(np.diagonal(covmean).imag, 0, atol=1e-3):
            raise ArithmeticError(f"FID: sqrtm has an imaginary component {np.max(np.abs(covmean.imag)):.3g}")
        covmean = covmean.real
    return float(diff @ diff + np.trace(s1) + np.trace(s2) - 2 * np.trace(covmean))


def fid_from_features(x: np.ndarray, y: np.ndarray) -> float:
    """FID of two (N, D) / (M, D) feature sets."""
    return frechet_distance(*feature_stats(x), *feature_stats(y))


__all__ = ["feature_stats", "fid_from_features", "frechet_distance"]
