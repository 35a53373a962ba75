"""Drive a serving graph from a plain script: start it, send goals, read feedback, cancel one.

    lca-ros launch unicycle --serve &          # the graph stays up and serves /lca/solve
    python examples/serve_client.py            # this script: three goals, one executed, one canceled

Each answer equals `lca-ros solve unicycle --ic K --set fused=false`; `answer.verified` is None
here (no LCA_ROS_KEY_FILE: the launch's key is its own), True where the script has the key.
"""

from __future__ import annotations

from lca_ros import api
from lca_ros.client import GraphClient


def main() -> None:
    with GraphClient("/lca") as client:
        info = client.server_info()
        print(f"server {info['action']} on {info['host']}: {info['scenario']} (settings {info['settings_hash']})")
        problem = api.resolve(info["scenario"]).problem
        for ic in (1, 2):
            x0 = api.resolve(info["scenario"], ic=ic).problem.x0
            answer = client.solve(x0, problem=problem)
            print(f"ic {ic}: {answer.status}, {answer.result.iterations} ADMM iterations, "
                  f"cost {problem.cost(answer.result.x, answer.result.u):.4f}")
        answer = client.solve(execute=True, problem=problem,
                              on_feedback=lambda fb: fb.executing and fb.step % 5 == 0
                              and print(f"  step {fb.step}: tracking error {fb.tracking_error:.3f}"))
        print(f"executed from the plant's state: success {answer.closed_loop['success']}")
        handle = client.send(client.goal(tol=1e-300))  # a long solve, then canceled
        client.cancel(handle)
        print(f"canceled goal: {client.result(handle).status}")


if __name__ == "__main__":
    main()
