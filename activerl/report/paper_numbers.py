"""The paper's published numbers (D4RL-normalised), to set our results beside them."""

# Table 1: BC, Offline, Offline+FT, Offline+RND, Offline+AC (ours), % fewer interactions.
TABLE1 = {
    "maze2d-medium-easy": {"bc": -4.5, "offline": -4.0, "finetune": 77.5, "rnd": 59.1, "active": 134.3,
                           "fewer": 62.5},
    "maze2d-large-easy": {"bc": 1.7, "offline": -2.0, "finetune": 21.7, "rnd": 10.2, "active": 197.3,
                          "fewer": 75.0},
    "maze2d-large-hard": {"bc": -2.3, "offline": -2.0, "finetune": 6.0, "rnd": 1.0, "active": 201.7,
                          "fewer": 62.5},
    "halfcheetah-random-30": {"bc": 2.3, "offline": 13.5, "finetune": 36.9, "rnd": 41.8, "active": 42.5,
                              "fewer": 60.0},
    "hopper-random-30": {"bc": 4.2, "offline": 8.2, "finetune": 26.3, "rnd": 23.6, "active": 28.1,
                         "fewer": 55.5},
    "walker2d-random-30": {"bc": 2.0, "offline": 7.9, "finetune": 9.1, "rnd": 10.8, "active": 11.4,
                           "fewer": 33.3},
    "halfcheetah-medium-30": {"bc": 42.8, "offline": 48.3, "finetune": 59.1, "rnd": 58.1, "active": 62.7,
                              "fewer": 50.0},
    "hopper-medium-30": {"bc": 54.0, "offline": 68.1, "finetune": 93.4, "rnd": 88.4, "active": 96.7,
                         "fewer": 37.5},
    "walker2d-medium-30": {"bc": 73.1, "offline": 83.6, "finetune": 84.9, "rnd": 85.2, "active": 88.5,
                           "fewer": None},
    # antmaze: IQL for the offline and fine-tuning phases (100 x success)
    "antmaze-umaze-30": {"bc": 62.0, "offline": 86.7, "finetune": 86.1, "rnd": 81.5, "active": 88.1,
                         "fewer": 37.5},
    "antmaze-umaze-diverse-30": {"bc": 54.0, "offline": 56.0, "finetune": 43.9, "rnd": 39.2, "active": 71.6,
                                 "fewer": 50.0},
    "antmaze-medium-play-30": {"bc": 0.0, "offline": 59.0, "finetune": 68.9, "rnd": 56.8, "active": 73.1,
                               "fewer": 37.5},
    "antmaze-medium-diverse-30": {"bc": 1.3, "offline": 62.3, "finetune": 68.5, "rnd": 62.1, "active": 73.8,
                                  "fewer": 25.0},
    "antmaze-large-play-30": {"bc": 0.0, "offline": 10.3, "finetune": 19.9, "rnd": 14.0, "active": 22.8,
                              "fewer": 25.0},
    "antmaze-large-diverse-30": {"bc": 0.0, "offline": 9.0, "finetune": 19.8, "rnd": 9.9, "active": 22.9,
                                 "fewer": 37.5},
}

# The learner of Table 1's offline and fine-tuning columns where it is not TD3+BC: our rows for
# those tasks are labelled `<learner>-<method>`.
TABLE1_LEARNER = {task: "iql" for task in TABLE1 if task.startswith("antmaze-")}

# Table 2: ablations (start I/A x exploration R/P/U).
ABLATIONS = {
    "maze2d-large-easy": {"I+R": 45.5, "I+P": 0.7, "I+U": 51.1, "A+R": 88.1, "A+P": 92.9, "A+U": 133.8},
    "maze2d-large-hard": {"I+R": 25.0, "I+P": 0.2, "I+U": -1.5, "A+R": 74.6, "A+P": 139.9, "A+U": 176.3},
}

# Table 4: uncertainty-metric ablation.
METRICS = {
    "maze2d-medium-easy": {"var": 97.1, "mean": 108.8, "min": 105.6, "max": 110.1},
    "maze2d-large-easy": {"var": 111.3, "mean": 122.5, "min": 123.9, "max": 133.8},
    "maze2d-large-hard": {"var": 144.6, "mean": 170.8, "min": 159.2, "max": 176.3},
}


def paper_value(task: str, label: str) -> float | None:
    """The paper's number for a run label of ours (`bc-offline` is BC; the others are the methods
    of the paper's learner for the task: TD3+BC's unprefixed labels, else `<learner>-<method>`)."""
    row = TABLE1.get(task, {})
    if label == "bc-offline":
        return row.get("bc")
    prefix = f"{TABLE1_LEARNER[task]}-" if task in TABLE1_LEARNER else ""
    if label.startswith(prefix) and label.removeprefix(prefix) in ("active", "finetune", "rnd", "offline"):
        return row.get(label.removeprefix(prefix))
    if label in ABLATIONS.get(task, {}):
        return ABLATIONS[task][label]
    if label.startswith("active-"):
        return METRICS.get(task, {}).get(label.removeprefix("active-"))
    return None
