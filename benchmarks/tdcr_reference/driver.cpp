// A driver for the TDCR benchmark's reference implementation (built beside a checkout of it, whose
// code stays outside continuumkit): reads load cases "t1 .. t6 fx fy fz lx ly lz" from stdin,
// prints per model: model, success, tip x y z, seconds.
#include "tendondrivenrobot.h"
#include <chrono>
#include <cmath>
#include <iostream>
#include <iomanip>
int main() {
    TendonDrivenRobot robot;
    std::array<double,2> length{0.2, 0.2};
    std::array<int,2> disks{10, 10};
    std::array<double,2> pr{0.01, 0.01};
    std::vector<Eigen::Vector3d> routing;
    for (int s = 0; s < 2; ++s) {
        routing.push_back(Eigen::Vector3d(0, pr[s], 0));
        routing.push_back(Eigen::Vector3d(pr[s]*std::cos(-M_PI/6), pr[s]*std::sin(-M_PI/6), 0));
        routing.push_back(Eigen::Vector3d(pr[s]*std::cos(7*M_PI/6), pr[s]*std::sin(7*M_PI/6), 0));
    }
    robot.setRobotParameters(length, 54e9, routing, disks, pr, 0.7e-3, false);
    const char* names[] = {"cosserat", "pcc", "prbm", "subsegment-cosserat"};
    TendonDrivenRobot::Model models[] = {TendonDrivenRobot::Model::CosseratRod,
        TendonDrivenRobot::Model::PiecewiseConstantCurvature,
        TendonDrivenRobot::Model::PseudoRigidBody, TendonDrivenRobot::Model::SubsegmentCosseratRod};
    std::cout << std::setprecision(12);
    double v[12];
    while (true) {
        for (int i = 0; i < 12; ++i) if (!(std::cin >> v[i])) return 0;
        Eigen::MatrixXd q(6, 1);
        for (int i = 0; i < 6; ++i) q(i, 0) = v[i];
        Eigen::Vector3d f(v[6], v[7], v[8]), l(v[9], v[10], v[11]);
        for (int m = 0; m < 4; ++m) {
            Eigen::Matrix4d ee;
            auto t0 = std::chrono::steady_clock::now();
            bool ok = robot.forwardKinematics(ee, q, f, l, models[m]);
            double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
            std::cout << names[m] << " " << ok << " " << ee(0,3) << " " << ee(1,3) << " " << ee(2,3) << " " << dt << "\n";
        }
        std::cout.flush();
    }
}
