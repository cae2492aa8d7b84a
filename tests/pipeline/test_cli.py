import subprocess
import sys


def synth(*args, env, cwd=None):
    return subprocess.run([sys.executable, "-m", "synth.cli", *args], env=env, cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_bad_set_is_one_line_error(toy_pipeline, cli_env):
    out = synth("run", "-p", str(toy_pipeline), "--set", "toy_scale.factr=2", env=cli_env)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert lines == ["synth: error: unknown key `toy_scale.factr`. Did you mean: `factor`? Valid keys: factor, workers"]
    assert "Traceback" not in out.stderr


def test_set_without_a_value_is_one_line(toy_pipeline, cli_env):
    out = synth("status", "-p", str(toy_pipeline), "--set", env=cli_env)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "synth status: error: argument --set: expected one argument (see `synth status --help`)"
    ]
    out = synth("status", "-p", str(toy_pipeline), "--set", "toy_scale.factor", env=cli_env)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "synth: error: --set expects node.key=value, got 'toy_scale.factor'"
    ]


def test_unknown_stage_and_pipeline(toy_pipeline, cli_env):
    out = synth("run", "toy_scal", "-p", str(toy_pipeline), env=cli_env)
    assert out.returncode == 2 and "Did you mean: `toy_scale`" in out.stderr
    out = synth("status", "-p", "no-such-pipeline", env=cli_env)
    assert out.returncode == 2 and "unknown pipeline `no-such-pipeline`" in out.stderr


def test_run_status_inspect_clean(toy_pipeline, cli_env):
    out = synth("--quiet", "run", "-p", str(toy_pipeline), env=cli_env)
    assert out.returncode == 0, out.stderr
    status = synth("status", "-p", str(toy_pipeline), env=cli_env).stdout
    assert "toy_count" in status and "cached" in status and "total=10" in status and "total=30" in status
    inspect = synth("inspect", "toy_scale", "-p", str(toy_pipeline), env=cli_env)
    assert inspect.returncode == 0 and "integrity: OK" in inspect.stdout and "scaled.npz" in inspect.stdout
    assert "  config: factor=3\n  settings (not in the key): workers=0\n" in inspect.stdout
    changed = synth("status", "-p", str(toy_pipeline), "--set", "toy_scale.factor=4", env=cli_env).stdout
    assert "stale" in changed and "config changed: toy_scale.factor" in changed
    synth("--quiet", "run", "-p", str(toy_pipeline), "--set", "toy_scale.factor=4", env=cli_env)
    cleaned = synth("clean", "-p", str(toy_pipeline), "--set", "toy_scale.factor=4", env=cli_env)
    assert cleaned.stdout.count("removing") == 1  # the factor=3 run, superseded
    assert "cached" in synth("status", "-p", str(toy_pipeline), "--set", "toy_scale.factor=4", env=cli_env).stdout


def test_demo_prints_call_trace(tmp_path, cli_env):
    out = synth("demo", "--set", "demo.episodes=2", env=cli_env, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "fetch_key <- router" in out.stdout and "reach_goal <- router" in out.stdout
    assert "success rate 1.00 over 2 episodes" in out.stdout
    status = synth("status", "-p", "demo", "--set", "demo.episodes=2", env=cli_env, cwd=tmp_path).stdout
    assert "cached" in status and "success_rate=1" in status
    inspect = synth("inspect", "demo", "-p", "demo", "--set", "demo.episodes=2", env=cli_env, cwd=tmp_path)
    assert "traces.json" in inspect.stdout and "call trace" in inspect.stdout
