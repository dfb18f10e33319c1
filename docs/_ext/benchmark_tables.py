"""Tables of the speed benchmarks and of the demo's recorded run, read from their JSON files at build time
so the page never drifts from the committed results.

    .. env-speed-table:: ../../benchmarks/results/speed/env.json
    .. train-speed-table:: ../../benchmarks/results/speed/train.json
    .. threads-table:: ../../benchmarks/results/speed/threads.json
    .. update-speed-table:: ../../benchmarks/results/speed/update.json
    .. rnn-speed-table:: ../../benchmarks/results/speed/rnn.json
    .. demo-summary-table:: ../_static/demo_summary.json

A path is relative to the page; the page is rebuilt when the file changes.
"""

import json
from collections.abc import Callable
from typing import Any

from docutils import nodes
from sphinx.application import Sphinx
from sphinx.util.docutils import SphinxDirective


def list_table(header: list[str], rows: list[list[str]]) -> str:
    """reStructuredText of a list-table with one header row."""
    lines = [".. list-table::", "   :header-rows: 1", ""]
    for row in [header, *rows]:
        lines += [f"   * - {row[0]}", *(f"     - {cell}" for cell in row[1:])]
    return "\n".join(lines)


def machine_line(machine: dict[str, Any]) -> str:
    """Where and when a benchmark ran, with the load it ran under (the cores are shared)."""
    versions = ", ".join(
        f"{name.removesuffix('_version')} {value}"
        for name, value in machine.items()
        if name.endswith("_version")
    )
    return (
        f"Measured {machine['date'][:16].replace('T', ' ')} UTC on {machine['usable_cpus']} usable CPUs "
        f"({machine['processor']}, one-minute load average {machine['load_average_1min']:.1f} at the start); "
        f"Python {machine['python']}, {versions}."
    )


def env_speed_text(data: dict[str, Any]) -> str:
    """``python -m benchmarks.speed env``: agent-steps per second of every view and batch size."""
    rows = [
        [
            f"``{result['view']}``",
            str(result["n_envs"]),
            f"{result['agent_steps_per_s']:,.0f}",
            f"{result['best']:,.0f}",
        ]
        for result in data["results"]
    ]
    target = data["settings"]["target"]
    reached = ", ".join(f"``{view}`` {'yes' if ok else 'no'}" for view, ok in data["target_reached"].items())
    return "\n\n".join(
        [
            machine_line(data["machine"]),
            list_table(["view", "envs", "agent-steps/s (median)", "best repeat"], rows),
            f"Target: {target['agent_steps_per_s']:,.0f} agent-steps/s for ``{target['view']}`` at "
            f"{target['n_envs']} envs with {data['settings']['n_agents']} agents; reached: {reached}.",
        ]
    )


def _spread_rows(spread: dict[str, Any]) -> list[list[str]]:
    summary, rows = spread["summary"], []
    for n_envs in map(int, spread["steps"]):
        raw = summary[f"raw_env/{n_envs}/random"]["steps_per_s"]
        for mode in ("acting", "updates"):
            entry = summary[f"{n_envs}/{mode}"]
            ours = f"{entry['ours']}/{n_envs}/{mode}"
            theirs = summary.get(f"agilerl/{n_envs}/{mode}", {}).get("steps_per_s")
            rows.append(
                [
                    str(n_envs),
                    "acting only" if mode == "acting" else "with updates",
                    f"{raw:,.0f}",
                    f"{summary[ours]['steps_per_s']:,.0f} (``{entry['ours']}``)",
                    f"{theirs:,.0f}" if theirs else spread["agilerl"],
                    f"{entry['over_agilerl']:.2f}x" if "over_agilerl" in entry else "",
                    f"{entry['fraction_of_raw_env']:.0%}",
                    (
                        f"{entry['ceiling_fraction_of_raw_env']:.0%} / {entry['ceiling_over_agilerl']:.2f}x"
                        if "ceiling_over_agilerl" in entry
                        else ""
                    ),
                ]
            )
    return rows


def train_speed_text(data: dict[str, Any]) -> str:
    """``python -m benchmarks.speed train``: env steps per second of training, where the time goes, and
    returns."""
    blocks = [machine_line(data["machine"])]
    if "raw_env/1/random" in data.get("simple_spread", {}).get("summary", {}):  # (older runs: no such table)
        spread, load = data["simple_spread"], data["measured"]["simple_spread"]["load_average_1min"]
        blocks += [
            "mpe2 ``simple_spread_v4`` (3 agents, 64-64 nets, batch 1024 transitions, one update per 100 "
            f"env steps), medians of {spread['rounds']} alternating rounds (load average "
            f"{load[0]:.1f} to {load[1]:.1f}); ratios are "
            f"medians of per-round ratios; AgileRL {spread.get('agilerl_version') or spread['agilerl']}. The "
            "ceiling is a loop that costs only the raw env's step and our update (our windows with updates "
            "less those acting only): the most any cut of our own loop could reach, as a fraction of the raw "
            "env and over AgileRL:",
            list_table(
                ["envs", "mode", "raw env", "ours", "AgileRL", "ours / AgileRL", "ours / raw env", "ceiling"],
                _spread_rows(spread),
            ),
        ]
    returns = data.get("returns", {}).get("summary")
    if returns:
        rows = [
            [f"``{runner}``", str(r["seeds"]), f"{r['train_return']:.2f}", f"{r['eval_return']:.2f}"]
            for runner, r in returns.items()
        ]
        blocks += [
            "Returns after 300k steps (per-agent mean; medians over seeds):",
            list_table(["learner", "seeds", "training return (last 100)", "evaluation return (20)"], rows),
        ]
    if "step_profile" in data:
        profile = data["step_profile"]
        before, after = profile["before"], profile["after"]
        rows = [
            [
                label,
                f"{before['us_per_step'].get(label, 0.0):.0f}",
                f"{after['us_per_step'].get(label, 0.0):.0f}",
                f"{before['env_steps'].get(label, 0.0):.2f}",
                f"{after['env_steps'].get(label, 0.0):.2f}",
            ]
            for label in sorted(before["us_per_step"], key=lambda k: -before["env_steps"].get(k, 0.0))
        ]
        rows.append(
            [
                "**total**",
                f"{before['total_us_per_step']:.0f}",
                f"{after['total_us_per_step']:.0f}",
                f"{before['total_env_steps']:.2f}",
                f"{after['total_env_steps']:.2f}",
            ]
        )
        blocks += [
            f"One acting step, before (``{profile['previous_commit']}``) and after, medians of "
            f"{profile['rounds']} alternating rounds of {profile['steps']:,} steps; the last two columns are "
            "each layer's time over the env's own step in the same run, steadier than microseconds on a "
            "loaded machine:",
            list_table(["layer", "before (us)", "after (us)", "before / env", "after / env"], rows),
        ]
    if "arrival_acting" in data:
        rows = [
            [
                f"``{r['policy']}``",
                str(r["n_envs"]),
                f"{r['steps_per_s']:,.0f}",
                f"{r['fraction_of_raw_env']:.0%}",
            ]
            for r in data["arrival_acting"]
        ]
        blocks += [
            "The batched arrival env, acting only (``random``: the env alone with random actions):",
            list_table(["policy", "envs", "env steps/s", "of the raw env"], rows),
        ]
    if "arrival" in data:
        arrival = [
            [
                f"``{run['policy']}``",
                str(run["n_envs"]),
                f"{run['steps_per_s']:,.0f}",
                *(f"{run[f'{part}_fraction']:.0%}" for part in ("env", "update", "other")),
            ]
            for run in data["arrival"]
        ]
        blocks += [
            f"The arrival task, batches of {data['settings']['arrival_batch_episodes']} episodes, one update "
            "per 100 env steps (time shares of the whole run; the last run of this part, before issue 12):",
            list_table(["policy", "envs", "env steps/s", "env", "update", "other"], arrival),
        ]
    return "\n\n".join(blocks)


def threads_text(data: dict[str, Any]) -> str:
    """``python -m benchmarks.speed threads``: training speed per torch thread count, quiet and under load."""
    blocks = [machine_line(data["machine"])]
    for condition, result in data["conditions"].items():
        rows = [
            [
                str(r["n_envs"]),
                f"{r['threads']}{' (torch default)' if r['torch_default'] else ''}",
                f"{r['median_steps_per_s']:,.1f}",
                f"{r['median_ratio_to_one_thread']:.2f}",
            ]
            for r in result["results"]
        ]
        blocks += [
            f"**{condition}** ({result['cpu_burners']} CPU-burning processes started by the benchmark; "
            f"one-minute load average {result['load_average_1min_start']:.1f} at the start, "
            f"{result['load_average_1min_end']:.1f} at the end):",
            list_table(["envs", "torch threads", "env steps/s (median)", "ratio to 1 thread"], rows),
        ]
    return "\n\n".join(blocks)


def update_speed_text(data: dict[str, Any]) -> str:
    """``python -m benchmarks.speed update``: ms per R-MADDPG update, this tree against ``--peer`` commits."""
    blocks = [machine_line(data["machine"])]
    for result in data["results"]:
        names = list(result["runs"])
        previous = [name for name in names if name != "current"]
        rows = []
        for batch, s in result["summary"].items():
            for measure in ("cpu", "wall"):
                rows.append(
                    [
                        f"{batch} episodes, {measure}",
                        *(f"{s[f'{name}_{measure}_ms']:,.0f}" for name in names),
                        *(f"{s[f'{measure}_speedup_vs_{name}']:.2f}x" for name in previous),
                    ]
                )
        loads = [run["load_average_1min"] for runs in result["runs"].values() for run in runs]
        blocks += [
            f"**{result['threads']} torch thread(s)**, {len(result['runs']['current'])} rounds (one-minute "
            f"load average {min(loads):.1f} to {max(loads):.1f} over the runs); milliseconds per update, "
            "median over rounds:",
            list_table(
                ["batch, time", *names, *(f"speed-up vs {name}" for name in previous)],
                rows,
            ),
        ]
    return "\n\n".join(blocks)


def rnn_speed_text(data: dict[str, Any]) -> str:
    """``python -m benchmarks.speed rnn``: ms per update of LSTM and GRU, eager and compiled and the peers."""
    result, threads = data["result"], data["settings"]["threads"]
    names = list(result["runs"])
    pairs = [("gru_vs_lstm", "GRU over LSTM"), ("lstm_compiled_vs_eager", "compiled over eager, LSTM")]
    pairs += [("gru_compiled_vs_eager", "compiled over eager, GRU")]
    pairs += [(f"lstm_vs_{peer}", f"LSTM over {peer}") for peer in result["commits"]]
    # CPU time on one thread; wall time where threads run in parallel (CPU time then adds them up).
    measure = "cpu" if threads == 1 else "wall"
    rows = [
        [
            f"{batch} episodes",
            *(f"{s[f'{name}_{measure}_ms']:,.0f}" for name in names),
            *(f"{s[f'{measure}_{key}']:.2f}x" for key, _ in pairs),
            f"{s['lstm_compiled_compile_s']:.1f} / {s['gru_compiled_compile_s']:.1f}",
        ]
        for batch, s in result["summary"].items()
    ]
    loads = [run["load_average_1min"] for runs in result["runs"].values() for run in runs]
    return "\n\n".join(
        [
            machine_line(data["machine"]),
            f"**{threads} torch thread(s)**, {data['settings']['rounds']} rounds (one-minute load average "
            f"{min(loads):.1f} to {max(loads):.1f}); {measure} milliseconds per update, median over rounds, "
            "and speed-ups as medians of per-round ratios (above 1: faster):",
            list_table(
                ["batch", *names, *(f"speed-up, {label}" for _, label in pairs), "compile s (LSTM / GRU)"],
                rows,
            ),
        ]
    )


def demo_summary_text(data: dict[str, Any]) -> str:
    """``python -m sb3_rmaddpg.demo``'s ``summary.json``: the run, then the greedy teams' measures."""
    settings, machine = data["settings"], data["machine"]
    teams = {
        "random": "random team",
        "scripted": "scripted: straight to the goal, silent",
        "trained": "trained",
    }
    evaluation = data["evaluation"]
    rows = [
        [
            label,
            f"{evaluation[team]['team_dist']['mean']:.3f}",
            f"{evaluation[team]['team_diff']['mean']:.3f}",
            f"{evaluation[team]['messages_sent_last']['mean']:.1f}",
        ]
        for team, label in teams.items()
    ]
    threads = 1 if data["torch_threads"] == "auto" else data["torch_threads"]  # "auto" is 1 on CPU
    return "\n\n".join(
        [
            f"{data['label']}: ``python -m sb3_rmaddpg.demo`` ran {data['steps_run']:,} steps "
            f"({data['episodes']:,} episodes of {settings['n_envs']} batched envs, {data['updates']:,} "
            f"updates) in {data['train_seconds']:.0f} s of training, on {machine['usable_cpus']} CPUs "
            f"(one-minute load average {machine['load_average_1min']:.1f} at the end) with torch on "
            f"{threads} thread{'s' if threads != 1 else ''}. The greedy teams on {settings['eval_episodes']} "
            "fresh episodes (costs per step: lower is better):",
            list_table(["team", "team distance", "difference", "messages per episode"], rows),
        ]
    )


def json_table(render: Callable[[dict[str, Any]], str]) -> type[SphinxDirective]:
    """A directive that reads the JSON file named by its argument and shows ``render``'s text of it."""

    class JsonTable(SphinxDirective):
        required_arguments = 1

        def run(self) -> list[nodes.Node]:
            relative, absolute = self.env.relfn2path(self.arguments[0])
            self.env.note_dependency(relative)
            with open(absolute, encoding="utf-8") as file:
                return self.parse_text_to_nodes(render(json.load(file)))

    return JsonTable


def setup(app: Sphinx) -> dict[str, Any]:
    app.add_directive("env-speed-table", json_table(env_speed_text))
    app.add_directive("train-speed-table", json_table(train_speed_text))
    app.add_directive("threads-table", json_table(threads_text))
    app.add_directive("update-speed-table", json_table(update_speed_text))
    app.add_directive("rnn-speed-table", json_table(rnn_speed_text))
    app.add_directive("demo-summary-table", json_table(demo_summary_text))
    return {"parallel_read_safe": True, "parallel_write_safe": True}
