"""ament_python package deap_analysis: Analysis of DEAP bench runs: metrics, spectra, identification, reports, the paper comparison and the offline law comparison. Pure Python, no nodes."""

from setuptools import find_packages, setup

package_name = 'deap_analysis'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    tests_require=['pytest'],
    zip_safe=True,
    maintainer='deap-bench maintainers',
    maintainer_email='deap-bench@example.org',
    description='Analysis of DEAP bench runs: metrics, spectra, identification, reports, the paper comparison and the offline law comparison. Pure Python, no nodes.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'analyze = deap_analysis.cli:main',
            'identify = deap_analysis.identify_cli:main',
        ],
    },
)
