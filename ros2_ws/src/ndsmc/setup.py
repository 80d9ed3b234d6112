from glob import glob

from setuptools import find_packages, setup

package_name = 'ndsmc'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        # The parameter files (config/ of the repository, linked into the package), so
        # that an installed ndsmc finds its defaults in share/ndsmc/config.
        ('share/' + package_name + '/config', sorted(glob('config/*.yaml'))),
        # The viewer's web page with the vendored uPlot (MIT, uPlot.LICENSE): served by
        # the viewer itself, nothing fetched from elsewhere.
        ('share/' + package_name + '/web', sorted(glob('web/*'))),
    ],
    install_requires=['setuptools'],
    extras_require={'test': ['pytest']},
    zip_safe=True,
    maintainer='ndsmc maintainers',
    maintainer_email='maintainers@ndsmc.dev',
    description='ROS 2 nodes of ndsmc: plant simulator, neural observer, controller, '
                'rosbag2 recorder and replay.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'plant_sim = ndsmc.plant_sim_node:main',
            'neural_observer = ndsmc.observer_node:main',
            'controller = ndsmc.controller_node:main',
            'recorder = ndsmc.recorder_node:main',
            'replay = ndsmc.replay_node:main',
            'lifecycle = ndsmc.lifecycle_cli:main',
            'composed = ndsmc.composed_node:main',
            'viewer = ndsmc.viewer_node:main',
        ],
    },
)
