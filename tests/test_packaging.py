"""What an installed package needs beyond its modules: the MJCF and the sweep configs ship inside it, and
`reproduce` writes somewhere sensible without a checkout."""

from __future__ import annotations

import tomllib
from pathlib import Path

from selfimitate_jax import runtime
from selfimitate_jax.sim import model

ROOT = Path(__file__).resolve().parents[1]


def test_the_package_data_links_are_the_top_level_folders():
    """selfimitate_jax/assets and selfimitate_jax/sweeps are links to assets/ and sweeps/ (one copy of
    each file in the checkout), and the package reads them there."""
    for name in ("assets", "sweeps"):
        link = ROOT / "selfimitate_jax" / name
        assert link.is_symlink() and link.resolve() == (ROOT / name).resolve()
    assert model.assets_dir().resolve() == (ROOT / "assets").resolve()
    assert runtime.package_file("sweeps", "fig10.toml").read_bytes() == (ROOT / "sweeps" / "fig10.toml").read_bytes()


def test_every_shipped_file_is_in_the_package_data():
    """A wheel holds the files pyproject's package-data globs name: every MJCF and sweep config of the
    checkout, so an installed package can simulate and reproduce Fig. 10."""
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    package = ROOT / "selfimitate_jax"
    shipped = {p.relative_to(package).as_posix() for pattern in data["selfimitate_jax"] for p in package.glob(pattern)}
    needed = {f"assets/{p.name}" for p in (ROOT / "assets").iterdir()}
    needed |= {f"sweeps/{p.name}" for p in (ROOT / "sweeps").iterdir()}
    assert needed <= shipped, needed - shipped
    assert {"assets/mirror_scene.xml", "assets/darwin_op.xml", "sweeps/fig10.toml"} <= shipped


def test_reproduce_writes_to_results_of_the_checkout_else_of_the_working_folder(tmp_path, monkeypatch):
    assert runtime.default_results_dir() == ROOT / "results"
    monkeypatch.setattr(runtime, "_PROJECT_ROOT", tmp_path)  # an installed package: site-packages above it
    assert runtime.default_results_dir() == Path("results")
