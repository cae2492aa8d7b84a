"""Every environment synth makes, registered with Gymnasium on import.

* :mod:`synth.envs.minigrid`: MiniGrid as the teacher sees it (``synth/<name>-Egocentric-v0``)
  and :func:`~synth.envs.minigrid.make_env`, which makes any registered id with a clear error;
* :mod:`synth.envs.vizdoom`: ViZDoom scenarios as Section 5.7 sees them (``synth/Vizdoom*-v0``);
* :mod:`synth.envs.procgen`: Procgen heist and coinrun over gym3 (``synth/Procgen*-v0``);
* :mod:`synth.envs.browser`: BrowserEnv, a real Chromium (``BrowserEnv-*``);
* :mod:`synth.envs.files`: FilesEnv, a real pcmanfm on its own Xvfb display (``FilesEnv-*``);
* :mod:`synth.envs.common`: pointer, fovea and action code shared by the interface envs.

>>> import gymnasium as gym, synth.envs
>>> "BrowserEnv-Form-L0-v0" in gym.registry and "synth/KeyCorridorS3R3-Egocentric-v0" in gym.registry
True
"""

from __future__ import annotations

import gymnasium as gym

from synth.envs.browser_frames import register_browser_frames_envs
from synth.envs.minigrid import register_teacher_envs
from synth.envs.procgen import register_procgen_envs
from synth.envs.vizdoom import register_vizdoom_envs

_BROWSER = "synth.envs.browser.env:BrowserEnv"

#: Registered BrowserEnv ids and the kwargs each fixes (any can be overridden in ``make``).
BROWSER_VARIANTS: dict[str, dict] = {
    "BrowserEnv-v0": {},
    "BrowserEnv-Zoomed-v0": {"observation_mode": "zoomed"},
    "BrowserEnv-Both-v0": {"observation_mode": "both"},
    "BrowserEnv-Absolute-v0": {"action_mode": "absolute"},
    **{
        f"BrowserEnv-Form-L{level}-v0": {"task": "form", "level": level, "observation_mode": "zoomed"}
        for level in range(5)
    },
    **{
        f"BrowserEnv-Navigate-L{level}-v0": {
            "task": "navigate",
            "level": level,
            "observation_mode": "zoomed",
        }
        for level in range(3)
    },
    **{
        f"BrowserEnv-Select-L{level}-v0": {
            "task": "select",
            "level": level,
            "observation_mode": "zoomed",
        }
        for level in range(3)
    },
}

#: MiniWoB++ pages of the ``miniwob`` package (``synth.envs.browser.miniwob.MINIWOB_TASKS``):
#: the 160 x 210 task area as the full frame, 8 px nudges.
MINIWOB_NAMES: tuple[str, ...] = (
    "click-test", "click-test-2", "click-button", "click-link", "click-button-sequence",
    "click-dialog", "click-dialog-2", "click-tab", "click-collapsible", "click-checkboxes",
    "click-option", "click-widget", "focus-text", "focus-text-2", "enter-text", "enter-password",
    "login-user",
)
BROWSER_VARIANTS.update({
    f"BrowserEnv-MiniWoB-{name}-v0": {
        "task": "miniwob", "miniwob_task": name, "viewport": (160, 210), "full_size": (160, 210),
        "observation_mode": "full", "cursor_step": 8,
    }
    for name in MINIWOB_NAMES
})


_FILES = "synth.envs.files.env:FilesEnv"

#: FilesEnv task names and their levels, as they appear in the registered ids.
FILES_LEVELS: dict[str, int] = {
    "Open": 4, "Select": 4, "Copy": 3, "Move": 3, "Rename": 3, "Delete": 3, "Mkdir": 2, "Find": 2,
}

#: Registered FilesEnv ids and the kwargs each fixes (any can be overridden in ``make``).
FILES_VARIANTS: dict[str, dict] = {
    "FilesEnv-v0": {"task": "open", "level": 1},
    "FilesEnv-Zoomed-v0": {"task": "open", "level": 1, "observation_mode": "zoomed"},
    "FilesEnv-Both-v0": {"task": "open", "level": 1, "observation_mode": "both"},
    "FilesEnv-Absolute-v0": {"task": "open", "level": 1, "action_mode": "absolute"},
    **{
        f"FilesEnv-{task}-L{level}-v0": {
            "task": task.lower(),
            "level": level,
            "observation_mode": "zoomed",
        }
        for task, n in FILES_LEVELS.items()
        for level in range(n)
    },
}


def register_envs() -> list[str]:
    """Register every environment variant with Gymnasium (idempotent).

    Returns:
        The registered ids.
    """
    for env_id, kwargs in BROWSER_VARIANTS.items():
        if env_id in gym.registry:
            continue
        # Episode length is the env's own (``max_steps``): it reports ``truncated`` itself, so
        # no TimeLimit wrapper is stacked on top.
        gym.register(id=env_id, entry_point=_BROWSER, kwargs=dict(kwargs), nondeterministic=True)
    for env_id, kwargs in FILES_VARIANTS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=_FILES, kwargs=dict(kwargs), nondeterministic=True)
    return [*register_teacher_envs(), *register_vizdoom_envs(), *register_procgen_envs(), *BROWSER_VARIANTS,
            *FILES_VARIANTS, *register_browser_frames_envs()]


register_envs()
