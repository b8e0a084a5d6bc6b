"""Headless Chromium renders standalone pages to PNG (software WebGL), for tests and figures."""

from __future__ import annotations

from pathlib import Path

from ..errors import GraspoptError

__all__ = ["CHROMIUM_FLAGS", "find_chromium", "screenshot"]


CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--virtual-time-budget=5000",
)


def find_chromium() -> str | None:
    """The path of a Chromium (or Chrome) executable, if there is one."""
    import shutil

    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def screenshot(page: str | Path, png: str | Path, size: tuple[int, int] = (1024, 768), timeout_s: float = 120) -> Path:
    """Render a standalone page to PNG with headless Chromium.

    Raises:
        GraspoptError: no Chromium on this machine, or it failed.
    """
    import subprocess
    import tempfile

    exe = find_chromium()
    if exe is None:
        raise GraspoptError("no Chromium found (Debian: apt-get install chromium)")
    out = Path(png).resolve()
    with tempfile.TemporaryDirectory() as profile:
        cmd = [
            exe,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={profile}",
            f"--screenshot={out}",
            f"--window-size={size[0]},{size[1]}",
            Path(page).resolve().as_uri(),
        ]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
    if r.returncode != 0 or not out.is_file():
        raise GraspoptError(f"Chromium could not render {page}: exit {r.returncode}")
    return out
