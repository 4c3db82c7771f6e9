"""`fuse models`: listing, equations, F/G/Q printing and user errors (CliRunner)."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

from fusecli.cli import cli
from fusecli.errors import ConfigError, ModelError
from fusecli.models.registry import MODELS, create_model


@pytest.fixture(scope="module")
def runner() -> CliRunner:
    """A click test runner."""
    return CliRunner()


def test_listing_names_every_model(runner: CliRunner) -> None:
    """`fuse models` lists every registry entry with its states and parameters."""
    res = runner.invoke(cli, ["models"])
    assert res.exit_code == 0, res.output
    for name, spec in MODELS.items():
        assert name in res.output
        assert ", ".join(spec.states) in res.output
    assert "params: noise, noise_discretization, route, dim, order, input" in res.output


def test_show_equations_and_state_order(runner: CliRunner) -> None:
    """`fuse models ct_polar` prints equations, state order, units and parameters."""
    res = runner.invoke(cli, ["models", "ct_polar"])
    assert res.exit_code == 0, res.output
    assert "0:px [m], 1:py [m], 2:v [m/s], 3:h [rad], 4:omega [rad/s]" in res.output
    assert "sign typo" in res.output and "noise_discretization" in res.output
    res = runner.invoke(cli, ["models", "accelerometer"])
    assert res.exit_code == 0 and "R(q)ᵀ (a − g)" in res.output


def _matrix_after(text: str, label: str, rows: int) -> np.ndarray:
    lines = text.split(f"{label} =\n", 1)[1].splitlines()[:rows]
    return np.array([[float(v) for v in ln.replace("[", " ").replace("]", " ").split()]
                     for ln in lines])


def test_discretize_prints_F_G_Q(runner: CliRunner) -> None:
    """--discretize zoh --T prints the model's F, G and Q (values match the library)."""
    args = ["models", "kinematic", "-p", "dim=1", "-p", "order=2", "-p", "noise=2.0",
            "--discretize", "zoh", "--T", "0.5"]
    res = runner.invoke(cli, args)
    assert res.exit_code == 0, res.output
    F = _matrix_after(res.output, "F", 2)
    Q = _matrix_after(res.output, "Q", 2)
    np.testing.assert_allclose(F, [[1, 0.5], [0, 1]])
    np.testing.assert_allclose(Q, 2.0 * np.array([[0.5**3 / 3, 0.5**2 / 2], [0.5**2 / 2, 0.5]]),
                               rtol=1e-5)
    res = runner.invoke(cli, ["models", "kinematic", "-p", "dim=1", "--discretize", "bil",
                              "--T", "0.2"])
    assert res.exit_code == 0, res.output
    G = _matrix_after(res.output, "G", 2)
    np.testing.assert_allclose(G[:, 0], [0.01, 0.1])  # T²/4, T/2
    res = runner.invoke(cli, ["models", "quaternion", "--discretize", "zoh", "--T", "0.1",
                              "--u", "0.1,0,0.2"])
    assert res.exit_code == 0, res.output
    F = _matrix_after(res.output, "F", 4)
    m = create_model("quaternion")
    np.testing.assert_allclose(F, m.jacobians(m.default_state(), [0.1, 0, 0.2], 0.1)[0],
                               atol=1e-6)


def test_user_errors_are_fuse_errors(runner: CliRunner) -> None:
    """Unknown model / parameter / bad option values raise FuseErrors with suggestions."""
    res = runner.invoke(cli, ["models", "quaternoin"])
    assert isinstance(res.exception, ModelError)
    assert "did you mean 'quaternion'" in str(res.exception)
    res = runner.invoke(cli, ["models", "ct_polar", "-p", "nosie=1"])
    assert isinstance(res.exception, ModelError) and "noise" in str(res.exception)
    res = runner.invoke(cli, ["models", "accelerometer", "--discretize", "zoh"])
    assert isinstance(res.exception, ModelError)
    res = runner.invoke(cli, ["models", "ct_polar", "--discretize", "zoh", "--x", "1,2"])
    assert isinstance(res.exception, ConfigError) and "5 values" in str(res.exception)


def test_main_prints_one_line_and_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    """Through the console entry point a model error is one line on stderr, exit code 2."""
    from fusecli.cli import main

    with pytest.raises(SystemExit) as ei:
        main(["models", "ct_polr"])
    assert ei.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "model error" in err and "ct_polar" in err
