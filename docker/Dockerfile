# DifNav on a full ROS 2 Jazzy (ros-base) with the real ROS CLI (ros2 run/topic/bag, launch).
# Build from the repository root:  docker build -f docker/Dockerfile -t difnav:jazzy .
FROM ros:jazzy-ros-base

ARG DEBIAN_FRONTEND=noninteractive
RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-pip python3-venv python3-dev cmake g++ \
        python3-colcon-common-extensions ros-jazzy-rosbag2-storage-mcap \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /difnav
# The same pinned requirements file as `make setup` (CPU torch), into a venv that sees the apt ROS
# Python packages. The ROS wheels of ros-wheels.txt are not used here: apt provides ROS.
COPY requirements.txt ./
RUN python3 -m venv --system-site-packages /difnav/.venv \
    && /difnav/.venv/bin/pip install --no-cache-dir -r requirements.txt \
        --extra-index-url https://download.pytorch.org/whl/cpu

COPY . .
RUN rm -rf ros2_ws/build ros2_ws/install ros2_ws/log \
    && bash -c '. /opt/ros/jazzy/setup.bash && . /difnav/env.sh && cd ros2_ws \
       && colcon build --symlink-install --cmake-args -DPython3_EXECUTABLE=/difnav/.venv/bin/python'

RUN echo '. /difnav/env.sh' >> /root/.bashrc
ENTRYPOINT ["/bin/bash", "-c", ". /difnav/env.sh && exec \"$@\"", "--"]
CMD ["bash"]
