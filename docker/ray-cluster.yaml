# Ray's cluster launcher on machines you already have (`ray up docker/ray-cluster.yaml`),
# with coopt's image on every node and Ray's token authentication on. Fill in the IPs
# and the ssh user; put the cluster's secret on every machine first, e.g.
#   printf 'RAY_AUTH_MODE=token\nRAY_AUTH_TOKEN=%s\n' "$(openssl rand -hex 16)" | sudo tee /etc/coopt/ray.env
# (the same file everywhere; the coordinator needs the same two variables, see README
# "Scaling out"). Checked against Ray's own schema in tests/test_docker.py.
cluster_name: coopt
provider:
  type: local
  head_ip: 10.0.0.1
  worker_ips: [10.0.0.2, 10.0.0.3]
auth:
  ssh_user: coopt
docker:
  image: coopt:latest
  container_name: coopt
  pull_before_run: false
  run_options: ["--env-file=/etc/coopt/ray.env", "--shm-size=2g"]
# The head schedules but does not train: trainer actors go to the workers.
head_start_ray_commands:
  - ray start --head --port=6379 --num-cpus=0 --include-dashboard=false --disable-usage-stats --autoscaling-config=~/ray_bootstrap_config.yaml
worker_start_ray_commands:
  - ray start --address=$RAY_HEAD_IP:6379 --disable-usage-stats
