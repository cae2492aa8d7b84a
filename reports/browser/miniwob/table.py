import pandas as pd
old = pd.concat([pd.read_csv(f"reports/browser/miniwob/miniwob_part{i}.csv") for i in (1, 2)])
src = {}
for part in ("miniwob50_part1.csv", "miniwob50_part2.csv"):
    try:
        new = pd.read_csv(f"reports/browser/miniwob/{part}")
    except FileNotFoundError:
        continue
    src.update({r.env_id: (part, r) for r in new.itertuples()})
for r in old.itertuples():
    src.setdefault(r.env_id, (f"miniwob_part{1 if r.env_id in set(pd.read_csv('reports/browser/miniwob/miniwob_part1.csv').env_id) else 2}.csv", r))
print("| id | check_env | random episodes | random success | random return | random steps | scripted success | scripted return | file |")
print("|---|---|---|---|---|---|---|---|---|")
for env_id in old.env_id:
    f, r = src[env_id]
    name = env_id.removeprefix("BrowserEnv-MiniWoB-").removesuffix("-v0")
    print(f"| `{name}` | {r.check_env} | {r.episodes} | {r.random_success:.2f} | {r.random_return:+.2f} | {r.random_steps:.1f} | {r.scripted_success:.2f} | {r.scripted_return:+.2f} | `{f}` |")
