"""ament_python package deap_driver: Load-cell and high-voltage amplifier drivers of the DEAP bench, with sim and serial backends."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'deap_driver'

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
    description="Load-cell and high-voltage amplifier drivers of the DEAP bench, with sim and serial backends.",
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'load_cell = deap_driver.load_cell_node:main',
            'hv_amplifier = deap_driver.hv_amplifier_node:main',
        ],
    },
)
