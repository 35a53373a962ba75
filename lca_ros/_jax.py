"""JAX set-up shared by every module that traces code: float64 and the persistent compile cache.

Every module of lca_ros that uses JAX imports this first (it runs once; :mod:`lca_ros.core` itself
does not, so that its declarations load without JAX). The cache lives in the user cache directory
(``$XDG_CACHE_HOME/lca_ros/jax`` or ``~/.cache/lca_ros/jax``; ``LCA_ROS_JAX_CACHE`` overrides
it, an empty value turns it off), so a second process solving the same scenario loads the
compiled iLQR instead of compiling it again. ``jnp`` is ``jax.numpy``, configured: the systems take it
from here when their vector fields are first evaluated (``from .._jax import jnp``).
"""

from __future__ import annotations

import os
from pathlib import Path

import jax
import jax.numpy as jnp

__all__ = ["configure", "jnp"]


def _cache_dir() -> str | None:
    override = os.environ.get("LCA_ROS_JAX_CACHE")
    if override is not None:
        return override or None
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return str(Path(base) / "lca_ros" / "jax")


def configure() -> None:
    jax.config.update("jax_enable_x64", True)
    jax.config.update("jax_platforms", os.environ.get("JAX_PLATFORMS", "cpu") or "cpu")
    cache = _cache_dir()
    if cache:
        Path(cache).mkdir(parents=True, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", cache)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


configure()
