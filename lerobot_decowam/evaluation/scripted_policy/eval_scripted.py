"""`lerobot-eval` with the scripted policy registered:
`python -m lerobot_decowam.evaluation.scripted_policy.eval_scripted --policy.type=scripted ...`."""

from lerobot.scripts.lerobot_eval import main

from lerobot_decowam.evaluation.scripted_policy import configuration_scripted  # noqa: F401  (registers --policy.type=scripted)

if __name__ == "__main__":
    main()
