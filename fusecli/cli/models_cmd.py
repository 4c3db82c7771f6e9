"""``fuse models``: list the model library, show a model's equations, print F, G and Q."""

from __future__ import annotations

import click
import numpy as np
import yaml

from fusecli.errors import ConfigError, ModelError


def _parse_params(items: tuple[str, ...]) -> dict[str, object]:
    """``KEY=VALUE`` pairs (values parsed as YAML) → dict."""
    out: dict[str, object] = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--param expects KEY=VALUE, got {item!r}", where="--param",
                              hint="e.g. --param order=3 --param noise=[0.1,0.2]")
        key, value = item.split("=", 1)
        out[key.strip()] = yaml.safe_load(value)
    return out


def _parse_vec(text: str | None, n: int, what: str) -> np.ndarray | None:
    """Comma-separated floats of length n, or None."""
    if text is None:
        return None
    try:
        vals = np.array([float(v) for v in text.replace(" ", "").split(",") if v != ""])
    except ValueError:
        raise ConfigError(f"{what} must be comma-separated numbers, got {text!r}",
                          where=what) from None
    if vals.shape != (n,):
        raise ConfigError(f"{what} needs {n} values, got {vals.size}", where=what)
    return vals


def _fmt(name: str, M: np.ndarray) -> str:
    body = np.array2string(np.atleast_2d(M), precision=6, suppress_small=True, max_line_width=120)
    return f"{name} =\n{body}"


def _listing() -> str:
    from fusecli.models.registry import MODELS

    rows = []
    for name, spec in MODELS.items():
        inst = spec.default()
        states = ", ".join(inst.state_names)
        inputs = ", ".join(getattr(inst, "input_names", ())) or "—"
        params = ", ".join(spec.params)
        rows.append((name, spec.kind, states, inputs, params))
    width = max(len(r[0]) for r in rows)
    lines = []
    for r in rows:
        lines.append(f"{r[0]:<{width}}  {r[1]:<6}  states: {r[2]}")
        lines.append(f"{'':<{width}}          inputs: {r[3]};  params: {r[4]}")
    return "\n".join(lines)


@click.command("models")
@click.argument("name", required=False)
@click.option("--param", "-p", "params", multiple=True, metavar="KEY=VALUE",
              help="Model parameter (value parsed as YAML), repeatable.")
@click.option("--discretize", type=click.Choice(["zoh", "foh", "bil"]), default=None,
              help="Print F, G (and Q): zoh = the model's own discretisation Jacobians "
                   "(its route); foh/bil = c2d of the linearisation (A, B_w) at x.")
@click.option("--T", "T", type=float, default=0.01, show_default=True,
              help="Sample period [s] for --discretize.")
@click.option("--x", "x_text", default=None, help="Operating point, comma-separated state.")
@click.option("--u", "u_text", default=None, help="Input, comma-separated.")
def command(name: str | None, params: tuple[str, ...], discretize: str | None, T: float,
            x_text: str | None, u_text: str | None) -> None:
    """List the model library, or show one model's equations, state order and F, G, Q.

    \b
    Examples:
      fuse models
      fuse models ct_polar
      fuse models kinematic -p dim=3 -p order=2 --discretize zoh --T 0.01 -p noise=0.5
      fuse models quaternion --discretize zoh --T 0.01 --u 0.1,0,0.2
    """
    from fusecli.models.base import MotionModel
    from fusecli.models.registry import MODELS, create_model
    from fusecli.models.sampling import c2d

    if name is None:
        if params or discretize:
            raise ConfigError("--param/--discretize need a model NAME",
                              hint="run `fuse models` to list the names")
        click.echo(_listing())
        return
    model = create_model(name, _parse_params(params), where="fuse models NAME")
    spec = MODELS[name]
    if discretize is None:
        click.echo(model.describe())
        click.echo("\nparameters")
        for p in spec.params.values():
            value = getattr(model.params, p.name)
            unit = f" [{p.unit}]" if p.unit else ""
            choices = f" (one of {', '.join(p.choices)})" if p.choices else ""
            click.echo(f"  {p.name} = {value!r}{unit}: {p.doc}{choices}")
        return
    if not isinstance(model, MotionModel):
        raise ModelError(f"'{name}' is a sensor model; --discretize applies to motion models",
                         where="--discretize")
    x = _parse_vec(x_text, model.n, "--x")
    x = model.default_state() if x is None else x
    u = _parse_vec(u_text, len(model.input_names), "--u")
    u = np.zeros(len(model.input_names)) if u is None else u
    click.echo(f"{name}: T = {T} s at x = {np.array2string(x, precision=4)}"
               + (f", u = {np.array2string(u, precision=4)}" if model.input_names else ""))
    click.echo(f"state order: {', '.join(model.state_names)};  noise: "
               f"{', '.join(model.noise_names)}")
    if discretize == "zoh":
        F, G = model.jacobians(x, u, T)
        click.echo(f"zoh via route {model.params.route}")
    else:
        F, G, _, J = c2d(model.A(x, u), model.Bw(x, u), None, None, T, discretize)
        click.echo(f"{discretize} of the linearisation (A, B_w) at x")
    click.echo(_fmt("F", F))
    click.echo(_fmt("G", G))
    if discretize != "zoh":
        click.echo(_fmt("J (direct term, C = I)", J))
    click.echo(f"noise PSD = {np.array2string(model.noise_psd, precision=6)} "
               f"({model.params.noise_discretization})")
    click.echo(_fmt("Q", model.Q(T, x, u)))
