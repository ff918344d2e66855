"""Train an SB3 agent on HalfQuadYaw-v1 and print its scorecard beside PD and LQI.

python train.py [--algo sac|td3|ppo] [--timesteps N] [--seed S] ...   (= halfquad train)
"""

import sys

from agents.cli import console_main

if __name__ == "__main__":
    sys.exit(console_main(["train", *sys.argv[1:]]))
