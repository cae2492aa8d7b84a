description: A hand-built policy graph (router + 3 scripted specialists) on MiniGrid DoorKey.
seed: 0
stages:
  demo:
    env_id: MiniGrid-DoorKey-8x8-v0
    episodes: 3
    k_min: 2
    k_max: 40
