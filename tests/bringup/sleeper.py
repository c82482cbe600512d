"""A process that never joins the ROS graph (launcher ready-timeout test)."""

import time

if __name__ == "__main__":
    time.sleep(120.0)  # s
