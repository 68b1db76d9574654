"""`lerobot-eval` with the scripted policy registered: `python eval_scripted.py --policy.type=scripted ...`.

Run as a script, this folder is the first entry of `sys.path`, so the policy's modules import under
the top-level names LeRobot's factory derives from each other (`configuration_scripted` ->
`modeling_scripted`, `processor_scripted`).
"""

import configuration_scripted  # noqa: F401  (registers --policy.type=scripted)
from lerobot.scripts.lerobot_eval import main

if __name__ == "__main__":
    main()
