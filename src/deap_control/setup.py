"""ament_python package deap_control: Force controllers of the DEAP bench: the paper's standard PID and its nonlinear controller, and two more laws made of the same parts (entry-point group deap_control.laws)."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'deap_control'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    tests_require=['pytest'],
    zip_safe=True,
    maintainer='deap-bench maintainers',
    maintainer_email='deap-bench@example.org',
    description="Force controllers of the DEAP bench: the paper's standard PID and its nonlinear controller.",
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'force_controller = deap_control.controller_node:main',
        ],
        # the control laws force_controller offers as controller_type (deap_control.laws.registry);
        # another package adds its own the same way
        'deap_control.laws': [
            'pid = deap_control.laws.pid:PidController',
            'nonlinear = deap_control.laws.nonlinear:NonlinearController',
            'feedforward = deap_control.laws.feedforward:FeedforwardController',
            'creep_compensated = deap_control.laws.creep:CreepCompensatedController',
        ],
    },
)
