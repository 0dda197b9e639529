# rosdep rules for the keys of package.xml that the public rosdep database does not define.
# Register once:  echo "yaml file://$PWD/config/rosdep.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-mirrax-control.list && rosdep update
python3-osqp-pip:
  debian:
    pip:
      packages: [osqp]
  ubuntu:
    pip:
      packages: [osqp]
