// The evaluator of a simulated run as a node (see evaluator_ros.hpp).
#include "poi_motion_ros/evaluator_ros.hpp"
#include "poi_motion_ros/node_main.hpp"

int main(int argc, char** argv) { return poi_motion_ros::run_node<poi_motion_ros::EvaluatorRos>(argc, argv, "evaluator"); }
