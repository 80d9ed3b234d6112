from setuptools import find_packages, setup

package_name = 'ndsmc_analysis'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools', 'numpy', 'rosbags', 'matplotlib', 'PyYAML'],
    # dask.distributed only for ndsmc-sweep --scheduler
    extras_require={'test': ['pytest'], 'cluster': ['distributed']},
    zip_safe=True,
    maintainer='ndsmc maintainers',
    maintainer_email='maintainers@ndsmc.dev',
    description='Reading ndsmc rosbag2 bags without ROS: info, metrics, figures, reports.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'ndsmc-analyze = ndsmc_analysis.analyze:main',
            'ndsmc-sweep = ndsmc_analysis.sweep:main',
            'ndsmc-tune = ndsmc_analysis.tune:main',
        ],
    },
)
